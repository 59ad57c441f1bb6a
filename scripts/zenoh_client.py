#!/usr/bin/env python3
"""Run a step or a sinusoid on a running `gateway serve --zenoh` and write the state stream.

Install the one dependency (Zenoh's Python API, the same 1.10 line as the gateway):

    python3 -m pip install -r scripts/requirements-zenoh.txt

Then, with a server running (`gateway serve --zenoh`, listening on tcp/127.0.0.1:7447):

    scripts/zenoh_client.py step --velocity 0.2 --duration 2 --csv step.csv
    scripts/zenoh_client.py sine --amplitude 0.1 --frequency 0.5 --duration 6 --csv sine.csv

The client announces itself with a liveliness token, so the server stops the motion it
started if this process dies. Each command gets the server's reply (printed as JSON on
stdout); a refusal exits 1 with the reason. The CSV has one row per published state of the
motion, with the columns of `gateway step --record` (times and positions relative to the
motion's start) followed by the server's cycle number and clock, the motion id, the absolute
position and the gain K_mu.
"""

import argparse
import csv
import json
import sys
import threading
import time

import zenoh

PREFIX = "canjoint"
QUERY_TIMEOUT_S = 5.0
# How long after the motion's planned end the client waits for its last state.
END_MARGIN_S = 10.0
# Fields of a state message beside its cycle row: numbers go after the row's columns, text is
# the same for every row of a motion and is left out (the reply and the status say it).
EXTRA_COLUMNS = ["seq", "server_t_s", "motion_id", "position_rad", "k_mu_per_s"]
TEXT_FIELDS = ["phase", "motion", "compensation"]


def session(connect):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", "2000")
    return zenoh.open(conf)


def query(s, key, payload, client_id):
    """The first reply to a query, as JSON."""
    for reply in s.get(key, payload=payload, attachment=client_id, timeout=QUERY_TIMEOUT_S):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_string())
        raise SystemExit(f"{key}: {reply.err.payload.to_string()}")
    raise SystemExit(f"no reply on {key}: is `gateway serve --zenoh` running there?")


def run_motion(s, base, joint, command, duration_s, client_id):
    """Sends `command`; the rows of the motion it started, as dicts: those of its first
    `duration_s` (the cycle that ends it already follows what comes next), as
    `gateway step --record` writes them."""
    states = []
    lock = threading.Lock()

    def on_state(sample):
        with lock:
            states.append(json.loads(sample.payload.to_string()))

    sub = s.declare_subscriber(f"{base}/{joint}/state", on_state)
    reply = query(s, f"{base}/{joint}/cmd", json.dumps(command), client_id)
    print(json.dumps(reply), flush=True)
    if not reply.get("ok"):
        sub.undeclare()
        raise SystemExit(f"refused: {reply.get('error')}")
    motion = reply["motion"]
    give_up = time.monotonic() + duration_s + END_MARGIN_S
    rows = []
    done = False
    while not done and time.monotonic() < give_up:
        time.sleep(0.05)
        with lock:
            fresh, states[:] = states[:], []
        for state in fresh:
            if state["motion_id"] == motion:
                if state["t_s"] < duration_s:
                    rows.append(state)
            elif rows:
                done = True
            if state["phase"] == "stopped":
                done = True
        if rows and not done:
            print(f"\r{command['cmd']}: {rows[-1]['t_s']:.2f} / {duration_s} s", end="", file=sys.stderr)
    print(file=sys.stderr)
    sub.undeclare()
    if not rows:
        raise SystemExit(f"no state of motion {motion} arrived")
    return rows


def cell(value):
    """A value as `gateway --record` writes it: NaN for a missing number, true/false."""
    if value is None:
        return "NaN"
    if isinstance(value, bool):
        return "true" if value else "false"
    return value


def write_csv(path, rows):
    columns = [k for k in rows[0] if k not in EXTRA_COLUMNS + TEXT_FIELDS] + EXTRA_COLUMNS
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: cell(v) for k, v in row.items()})


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--connect", action="append", default=None, help="server endpoint (tcp/127.0.0.1:7447)")
    p.add_argument("--name", default="canjoint", help="the gateway's name (serve --name)")
    p.add_argument("--joint", default="node1", help="node<N>")
    p.add_argument("--csv", required=True, help="where to write the state rows")
    sub = p.add_subparsers(dest="what", required=True)
    step = sub.add_parser("step", help="a velocity step from rest")
    step.add_argument("--velocity", type=float, required=True, help="rad/s")
    step.add_argument("--duration", type=float, default=3.0, help="s")
    step.add_argument("--ramp", type=float, default=0.0, help="s")
    sine = sub.add_parser("sine", help="a position sinusoid")
    sine.add_argument("--amplitude", type=float, required=True, help="rad")
    sine.add_argument("--frequency", type=float, required=True, help="Hz")
    sine.add_argument("--duration", type=float, default=6.0, help="s")
    args = p.parse_args()

    if args.what == "step":
        command = {"cmd": "step", "vel_rad_s": args.velocity, "ramp_s": args.ramp, "duration_s": args.duration}
    else:
        command = {"cmd": "sine", "amplitude_rad": args.amplitude, "frequency_hz": args.frequency,
                   "duration_s": args.duration}
    zenoh.init_log_from_env_or("error")
    s = session(args.connect or ["tcp/127.0.0.1:7447"])
    base = f"{PREFIX}/{args.name}"
    client_id = str(s.info.zid())
    token = s.liveliness().declare_token(f"{base}/client/{client_id}")
    try:
        rows = run_motion(s, base, args.joint, command, args.duration, client_id)
        write_csv(args.csv, rows)
        print(f"{len(rows)} states of motion {rows[0]['motion_id']} written to {args.csv}", file=sys.stderr)
    finally:
        token.undeclare()
        s.close()


if __name__ == "__main__":
    main()
