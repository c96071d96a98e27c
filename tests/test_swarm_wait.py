"""The Zenoh coordinator's main-loop wait: a Ctrl-C (the run's task being
cancelled) must end the run even when it lands as the loop is woken."""
from __future__ import annotations

import asyncio

import pytest

from coordinator.swarm import _woken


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
