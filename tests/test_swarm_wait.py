"""The Zenoh coordinator's main-loop wait: a Ctrl-C (the run's task being
cancelled) must end the run even when it lands as the loop is woken."""
from __future__ import annotations

import asyncio

import pytest

from coordinator.swarm import _off_the_loop, _woken
from stc.errors import InputError


async def test_a_cancellation_as_the_event_is_set_is_not_swallowed():
    wake = asyncio.Event()

    async def one_turn() -> str:
        await _woken(wake, 5.0)
        return "went on"

    task = asyncio.ensure_future(one_turn())
    await asyncio.sleep(0)      # the task now waits
    wake.set()                  # a message arrives ...
    task.cancel()               # ... as Ctrl-C does
    with pytest.raises(asyncio.CancelledError):
        await task


async def test_it_returns_when_woken_or_timed_out():
    wake = asyncio.Event()
    loop = asyncio.get_running_loop()
    loop.call_soon(wake.set)
    await asyncio.wait_for(_woken(wake, 60.0), 30.0)   # woken: long before its timeout
    wake.clear()
    await asyncio.wait_for(_woken(wake, 0.01), 30.0)   # not woken: the timeout ends it
    assert not wake.is_set()


async def test_work_off_the_loop_returns_or_raises_as_it_would_on_it():
    """The plan is built on a thread of its own (Ctrl-C is not held up);
    what it returns or raises reaches the coordinator as before."""
    wake = asyncio.Event()
    assert await _off_the_loop(lambda: 42, [], wake) == 42

    def bad_input():
        raise InputError("map: no such file")

    with pytest.raises(InputError, match="no such file"):
        await _off_the_loop(bad_input, [], wake)

    def stop():
        raise StopIteration   # (a future cannot hold one: it would never complete)

    with pytest.raises(RuntimeError, match="StopIteration"):
        await _off_the_loop(stop, [], wake)
    # (an interrupt raises KeyboardInterrupt, which escapes pytest's event
    # loop: tests/test_swarm.py's test_ctrl_c_while_the_plan_is_built_is_not_held_up
    # checks it in a process of its own)
