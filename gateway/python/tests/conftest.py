"""Shared helpers of the canjoint pytest suite (run by scripts/test.sh against the built wheel)."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
ARMS = REPO / "gateway" / "arms"


@pytest.fixture(scope="session")
def gateway_bin():
    """The `gateway` binary the CLI comparisons run (CANJOINT_GATEWAY, else target/debug)."""
    target = os.environ.get("CARGO_TARGET_DIR", str(REPO / "target"))
    path = pathlib.Path(os.environ.get("CANJOINT_GATEWAY", pathlib.Path(target) / "debug" / "gateway"))
    if not path.is_file():
        pytest.fail(f"no gateway binary at {path}: build it (cargo build -p canjoint-gateway-cli) or set CANJOINT_GATEWAY")
    return path


def candump_frames(path):
    """The frames of a candump -L file: (time s, CAN id, data bytes)."""
    frames = []
    for line in pathlib.Path(path).read_text().splitlines():
        stamp, _iface, frame = line.split()
        can_id, data = frame.split("#")
        frames.append((float(stamp.strip("()")), int(can_id, 16), bytes.fromhex(data)))
    return frames


# ODrive CANSimple: id = node << 5 | command.
HEARTBEAT = 0x01
SET_AXIS_STATE = 0x07
AXIS_IDLE = 1
AXIS_CLOSED_LOOP = 8


def safe_stop_recorded(path, node=0):
    """Whether the candump record ends in the safe stop of `node`: the IDLE request sent, then
    a heartbeat of the drive in IDLE, with no closed-loop request after it."""
    frames = candump_frames(path)
    requests = [
        (t, int.from_bytes(d[:4], "little"))
        for t, i, d in frames
        if i == (node << 5 | SET_AXIS_STATE)
    ]
    idle_requests = [t for t, state in requests if state == AXIS_IDLE]
    if not idle_requests or any(state == AXIS_CLOSED_LOOP and t > idle_requests[0] for t, state in requests):
        return False
    beats = [(t, d[4]) for t, i, d in frames if i == (node << 5 | HEARTBEAT) and len(d) >= 5]
    return any(t > idle_requests[0] and state == AXIS_IDLE for t, state in beats) and beats[-1][1] == AXIS_IDLE
