"""Encodes and decodes ODrive CANSimple frames with ODrive's CAN database (the DBC files that
the odrive-can package ships) through cantools, as an independent reference for the gateway's
own codec (tests/tests/odrive_dbc_reference.rs).

Reads one JSON object on stdin:
  {"profiles": {PROFILE: {"dbc": "odrive-cansimple-0.6.10",
                          "encode": [{"message": "Set_Input_Pos",
                                      "signals": ["Input_Pos", "Vel_FF", "Torque_FF"],
                                      "cases": [[node, value, ...], ...]}, ...],
                          "decode": [{"message": "Heartbeat",
                                      "signals": ["Axis_Error", ...],
                                      "cases": [[node, "payload hex"], ...]}, ...]}}}
and prints one JSON object with, per profile, the DBC's VERSION and, per message, what the
database says of it (the frame id for nodes 0..7, which is all it describes; its length; the
bytes its signals cover), then the results in request order: an encoded payload in hex, or
null where cantools refuses the values; a decoded frame as the listed signals' values, an
integer signal as a number, a float signal as the hex of its IEEE double bits (so NaN and
infinities survive JSON).
"""

import json
import struct
import sys

import cantools
from odrive_can import get_dbc

NODES = range(8)


def layout(db, name):
    """The frame ids, the length and the bytes the signals cover, of message `name`."""
    messages = [db.get_message_by_name(f"Axis{node}_{name}") for node in NODES]
    covered_bits = max((s.start + s.length for s in messages[0].signals), default=0)
    return {
        "frame_ids": [m.frame_id for m in messages],
        "length": messages[0].length,
        "signal_bytes": (covered_bits + 7) // 8,
    }


def encode(db, job):
    messages = [db.get_message_by_name(f"Axis{node}_{job['message']}") for node in NODES]
    out = []
    for node, *values in job["cases"]:
        try:
            data = messages[node].encode(dict(zip(job["signals"], values)))
        except (OverflowError, ValueError, cantools.database.EncodeError):
            out.append(None)
            continue
        out.append(data.hex().upper())
    return out


def reported(value):
    if isinstance(value, float):
        return struct.pack(">d", value).hex()
    return int(value)


def decode(db, job):
    messages = [db.get_message_by_name(f"Axis{node}_{job['message']}") for node in NODES]
    out = []
    for node, payload in job["cases"]:
        signals = messages[node].decode(bytes.fromhex(payload), decode_choices=False)
        out.append([reported(signals[name]) for name in job["signals"]])
    return out


def main():
    request = json.load(sys.stdin)
    answer = {}
    for profile, work in request["profiles"].items():
        db = get_dbc(work["dbc"])
        names = {job["message"] for job in work["encode"] + work["decode"]}
        answer[profile] = {
            "version": db.version,
            "layouts": {name: layout(db, name) for name in sorted(names)},
            "encode": [encode(db, job) for job in work["encode"]],
            "decode": [decode(db, job) for job in work["decode"]],
        }
    # json.dumps, not json.dump: dump encodes in pure Python, ten times slower here.
    sys.stdout.write(json.dumps(answer))


if __name__ == "__main__":
    main()
