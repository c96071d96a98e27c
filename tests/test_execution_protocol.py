"""The execution messages on the wire (issue 16): they round-trip, speak only
for their sender, and malformed ones are rejected, never raised into an agent."""
from __future__ import annotations

import msgpack
import pytest

from protocol.codec import CODES, MAX_REACHED, DecodeError, Limits, decode, encode
from protocol.messages import COORD, REGISTRY, Execute, Fault, Pose, Progress, ProgressAck

KEY = bytes(range(32))
L = Limits(4, 100, KEY)

SAMPLES = [
    (COORD, Execute(1, 250, ((0, 0), (0, 1), (1, 1)))),
    (2, Pose(2, 17, 3, 9, 1234, 40)),
    (1, Progress(1, ((5, 0, 1, 500), (6, 0, 2, 600)))),
    (COORD, ProgressAck(3, 6)),
    (0, Fault(0, 12, 9000, "stuck")),
]


def test_codes_are_from_40_up_and_every_sample_round_trips():
    for typ in (Execute, Pose, Progress, ProgressAck, Fault):
        assert REGISTRY[typ].code >= 40
    for sender, msg in SAMPLES:
        assert decode(encode(msg, sender, 3, KEY), L) == (sender, 3, msg)


def test_pose_progress_and_fault_must_speak_for_their_robot():
    for msg in (Pose(2, 0, 0, 0, 0, 0), Progress(2, ()), Fault(2, 0, 0, "silent")):
        with pytest.raises(DecodeError, match="sent by 1"):
            decode(encode(msg, 1, 0, KEY), L)
    for msg in (Execute(1, 0, ()), ProgressAck(1, 0)):
        with pytest.raises(DecodeError, match="not from the coordinator"):
            decode(encode(msg, 1, 0, KEY), L)


def raw(typ, sender: int, body) -> bytes:
    """A good envelope of ``typ`` with any body swapped in, correctly keyed:
    only the codec's field checks stand (the envelope's layout is the codec's;
    the body is its last item)."""
    from protocol.codec import mac

    sample = next(m for _, m in SAMPLES if type(m) is typ)
    env = msgpack.unpackb(encode(sample, sender, 0), use_list=True)
    assert env[1] == CODES[typ] and env[2] == sender
    env[-1] = body
    data = msgpack.packb(env)
    return data + mac(KEY, data)


@pytest.mark.parametrize("reached", [
    "steps",                                   # not a list
    [[1, 2, 3]],                               # three fields
    [[1, 2, 3, 4, 5]],                         # five
    [[1, 2, -3, 4]],                           # negative
    [[1, 2, 3, 4.5]],                          # a float time
    [[1, 2, 3, True]],                         # a bool is no int
    [[1, 2, 3, 1 << 63]],                      # too big
    [None],
    [[0, 0, 0, 0]] * (MAX_REACHED + 1),        # too many
])
def test_malformed_progress_is_rejected(reached):
    with pytest.raises(DecodeError):
        decode(raw(Progress, 1, [1, reached]), L)


@pytest.mark.parametrize("typ,sender,body", [
    (Pose, 1, [1, 0, 0, 0, -1, 0]),            # negative time
    (Pose, 1, [1, 0, 0, 0, 0]),                # a field short
    (Pose, 1, [7, 0, 0, 0, 0, 0]),             # no such robot
    (Fault, 1, [1, 0, 0, "x" * 201]),          # kind too long
    (Fault, 1, [1, 0, 0, 5]),                  # kind not a string
    (ProgressAck, COORD, [1, "3"]),
    (Execute, COORD, [1, -5, []]),
    (Execute, COORD, [1, 5, [[0, 1, 2]]]),              # a cell of three
    (Execute, COORD, [9, 5, []]),                       # no such robot
])
def test_other_malformed_execution_messages_are_rejected(typ, sender, body):
    with pytest.raises(DecodeError):
        decode(raw(typ, sender, body), L)


def test_a_full_progress_batch_fits_in_one_message():
    # The executor's default batch (256 steps) must stay far below the size limit.
    from execution.executor import ExecConfig
    from protocol.codec import MAX_MESSAGE

    big = 1 << 40
    msg = Progress(3, tuple((big + k, 9999, 9999, big) for k in range(ExecConfig().max_batch)))
    data = encode(msg, 3, 0, KEY)
    assert len(data) < MAX_MESSAGE // 4
    assert decode(data, L)[2] == msg


def test_a_long_path_fits_in_one_execute():
    from protocol.codec import MAX_MESSAGE

    path = tuple((r, c) for r in range(250) for c in (range(250) if r % 2 == 0
                                                      else range(249, -1, -1)))[:20000]
    data = encode(Execute(2, 500, path), COORD, 0, KEY)
    assert len(data) < MAX_MESSAGE
    assert decode(data, L)[2].path == path


def test_the_hand_built_envelope_decodes_when_well_formed():
    # So the rejections above are the field checks', not the envelope's.
    assert decode(raw(Progress, 1, [1, [[1, 2, 3, 4]]]), L)[2] == Progress(1, ((1, 2, 3, 4),))
    assert decode(raw(Pose, 1, [1, 0, 0, 0, 0, 0]), L)[2] == Pose(1, 0, 0, 0, 0, 0)
