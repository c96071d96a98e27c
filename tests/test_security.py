"""Authenticated runs: per-run message keys, senders that speak for
themselves, Zenoh user/password (issue 4, item 4)."""
from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest
import zenoh

from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from coordinator.swarm import SwarmOptions, free_port, plan_over_zenoh
from protocol.codec import CODES, DecodeError, Limits, decode, encode
from protocol.keys import Keys
from protocol.messages import PROTOCOL_VERSION, Award, Bid, Hello, Pause, Turn
from protocol.zenoh_bus import zenoh_config
from stc.maps import load_map, random_starts

ROOT = Path(__file__).resolve().parent.parent
KEY = bytes(range(32))
L = Limits(4, 100, KEY)


# -- the codec ------------------------------------------------------------------

def test_a_keyed_message_round_trips_and_any_change_is_caught():
    msg = Turn(3, 1, (Award(3, 7, 1, 12, -1, 0),))
    raw = encode(msg, 2, 5, KEY)
    assert decode(raw, L) == (2, 5, msg)
    for i in range(len(raw)):
        bad = bytearray(raw)
        bad[i] ^= 0x01
        with pytest.raises(DecodeError):
            decode(bytes(bad), L)


def test_unkeyed_or_wrongly_keyed_messages_are_rejected():
    msg = Hello(1, 99)
    with pytest.raises(DecodeError, match="authentication"):
        decode(encode(msg, 1, 0, bytes(32)), L)
    with pytest.raises(DecodeError):
        decode(encode(msg, 1, 0), L)  # no code at all


def test_a_message_must_speak_for_its_sender():
    # a valid MAC does not let robot 2 bid for robot 3, nor pause the run
    with pytest.raises(DecodeError, match="sent by 2"):
        decode(encode(Bid(0, 3, 5, False, 8, -1), 2, 0, KEY), L)
    with pytest.raises(DecodeError, match="not from the coordinator"):
        decode(encode(Pause(9, 0), 2, 0, KEY), L)
    assert decode(encode(Bid(0, 2, 5, False, 8, -1), 2, 0, KEY), L)[2].bidder == 2


# -- a forged bid on a real run ---------------------------------------------------

def forged_bids(robots: int, vertices: int) -> list[bytes]:
    """Well-formed bids, as an outsider can make them: claiming each robot,
    for the next few auctions, with no key or a guessed one."""
    out = []
    for k in range(0, 400, 7):
        for r in range(robots):
            body = Bid(k, r, k % vertices, True, 1, -1)
            raw = msgpack.packb((PROTOCOL_VERSION, CODES[Bid], r, 0, 0, body))
            out.append(raw)
            out.append(raw + bytes(16))
    return out


async def test_forged_bids_are_rejected_and_change_nothing():
    gm = load_map("office")
    starts = random_starts(gm, 6, 2)
    cfg = RunConfig(improve=False)
    ref = plan_in_process(gm, starts, cfg).plan
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "forged-bids"
    stop = threading.Event()
    sent = [0]

    def forger() -> None:
        conf = zenoh_config(mode="client", connect=[endpoint], connect_timeout_ms=20000)
        s = zenoh.open(conf)
        try:
            keys = Keys(run)
            bids = forged_bids(len(starts), 300)
            while not stop.is_set():
                for raw in bids[:200]:
                    for r in range(len(starts)):
                        s.put(keys.inbox(r), raw)
                        sent[0] += 1
                time.sleep(0.01)
        finally:
            s.close()

    task = asyncio.ensure_future(plan_over_zenoh(gm, starts, cfg, SwarmOptions(
        listen=[endpoint], run_id=run)))
    await asyncio.sleep(0.3)
    th = threading.Thread(target=forger)
    th.start()
    try:
        res = await asyncio.wait_for(task, 120)
    finally:
        stop.set()
        await asyncio.to_thread(th.join)
    assert sent[0] > 0
    assert res.stats["rejected"] > 0
    assert res.plan["robots"] == ref["robots"]


# -- hand-started agents need the key ---------------------------------------------

def _agent(endpoint: str, run: str, robot: int, key_file: Path | None, err: Path):
    cmd = [sys.executable, "-m", "cli", "agent", "--connect", endpoint, "--run", run,
           "--robot", str(robot)]
    if key_file is not None:
        cmd += ["--key-file", str(key_file)]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(err, "wb"))


async def test_agents_with_the_key_file_join_and_one_without_is_turned_away(tmp_path):
    gm = load_map("living-room")
    starts = list(gm.default_starts)
    key_file = tmp_path / "run.key"
    key_file.write_text(os.urandom(32).hex() + "\n")
    wrong = tmp_path / "wrong.key"
    wrong.write_text(os.urandom(32).hex() + "\n")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = "keyed"
    from cli.commands import read_key
    task = asyncio.ensure_future(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        spawn=False, run_id=run, listen=[endpoint], ready_timeout=60,
        key=read_key(key_file, create=False))))
    await asyncio.sleep(0.3)
    # The intruder first, while the coordinator waits for the robots: started
    # beside them, on a loaded machine it could come after the run had ended
    # and wait for a hub that was gone (CI).  It never gets a config it can
    # trust, and gives up on its own.
    intruder = _agent(endpoint, run, 0, wrong, tmp_path / "intruder.err")
    good = []
    try:
        icode = await asyncio.to_thread(intruder.wait, 30)
        good = [_agent(endpoint, run, i, key_file, tmp_path / f"a{i}.err")
                for i in range(len(starts))]
        res = await asyncio.wait_for(task, 60)
        codes = [await asyncio.to_thread(p.wait, 20) for p in good]
    finally:
        for p in good + [intruder]:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert codes == [0] * len(starts)
    assert icode == 2
    assert "authentication code" in (tmp_path / "intruder.err").read_text()
    assert res.plan["robots"] == plan_in_process(gm, starts, RunConfig()).plan["robots"]


# -- Zenoh user/password from the config ------------------------------------------

def _usrpwd_config(tmp_path: Path, user: str, password: str) -> Path:
    dictionary = tmp_path / "users.txt"
    dictionary.write_text("astc:s3cret\n")
    conf = {"transport": {"auth": {"usrpwd": {"user": user, "password": password,
                                              "dictionary_file": str(dictionary)}}}}
    path = tmp_path / f"zenoh-{user}-{password}.json5"
    path.write_text(json.dumps(conf))
    return path


async def test_a_run_with_zenoh_user_password_works(tmp_path):
    gm = load_map("living-room")
    starts = list(gm.default_starts)
    conf = _usrpwd_config(tmp_path, "astc", "s3cret")
    res = await asyncio.wait_for(plan_over_zenoh(gm, starts, RunConfig(), SwarmOptions(
        zenoh_config=conf)), 60)
    assert all(r["alive"] for r in res.plan["robots"])


def test_a_client_with_the_wrong_password_cannot_join(tmp_path):
    router_conf = _usrpwd_config(tmp_path, "astc", "s3cret")
    port = free_port()
    router = zenoh.open(zenoh_config(mode="router", listen=[f"tcp/127.0.0.1:{port}"],
                                     config_file=router_conf))
    try:
        bad = _usrpwd_config(tmp_path, "astc", "guess")
        with pytest.raises(zenoh.ZError):
            s = zenoh.open(zenoh_config(mode="client", connect=[f"tcp/127.0.0.1:{port}"],
                                        config_file=bad, connect_timeout_ms=2000))
            s.close()
        ok = zenoh.open(zenoh_config(mode="client", connect=[f"tcp/127.0.0.1:{port}"],
                                     config_file=router_conf, connect_timeout_ms=2000))
        ok.close()
    finally:
        router.close()


# -- ASTC_FAULTS ----------------------------------------------------------------

def test_the_fault_spec_knows_its_keys_and_refuses_the_rest():
    from protocol.bus import FaultyBus

    assert FaultyBus.parse("loss=0.05, dup=0.1,jitter=0.003,delay=0.005,seed=7") == {
        "loss": 0.05, "dup": 0.1, "jitter": 0.003, "delay": 0.005, "seed": 7}
    assert FaultyBus.parse("") == {}
    for bad in ("lose=0.1", "delay", "delay=fast", "loss=2", "jitter=-1", "seed=1.5"):
        with pytest.raises(ValueError, match="ASTC_FAULTS"):
            FaultyBus.parse(bad)
    # (a new user's trial: the last of two delays won silently; a known key
    # without its value was called unknown)
    with pytest.raises(ValueError, match="'delay' given twice"):
        FaultyBus.parse("delay=0.005,delay=0.1")
    with pytest.raises(ValueError, match="'delay' needs a value"):
        FaultyBus.parse("delay")


def test_a_fixed_delay_holds_every_message_that_long():
    from protocol.bus import FaultyBus

    sent, later = [], []

    class Wire:
        def send(self, src, dest, msg, epoch=0):
            sent.append((src, dest, msg))

    bus = FaultyBus.from_spec(Wire(), "delay=0.005", later=lambda d, fn: later.append((d, fn)))
    bus.send(0, 1, "a")
    bus.send(0, 0, "to myself")   # a step of its own: no wire, no delay
    assert sent == [(0, 0, "to myself")]
    assert [d for d, _ in later] == [0.005]
    later[0][1]()
    assert sent[-1] == (0, 1, "a")
