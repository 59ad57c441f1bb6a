#!/usr/bin/env python3
"""Host-side checks of the vcan VM run (scripts/vm-vcan-test.sh).

Reads the files that came back from the VM (results/: status.txt, <profile>-<experiment>.json,
<profile>-<log>.decoded.jsonl = `gateway decode` of each candump -L log) and the in-process
reference runs (reference/<profile>-<experiment>.json), prints one line per check, and exits
non-zero if any check fails. A missing file or field is a failure, never a skip.

Tolerances (VM over real SocketCAN vs in-process at the same 250 Hz rate, the same 4 ms
cyclic feedback and the same plant). The VM runs under qemu -icount, so its timing does not
depend on the host, but it is not the in-process run: frames cross vcan and two processes (a
cycle's feedback arrives 20-30 us after its command instead of at once or 50 us later), the
sim-node's plant steps on wall-clock deadlines (250 us) instead of in lock step with the loop,
and its noise is seeded per process. Measured, VM / in-process, over four runs:
  ODrive (both profiles): rise time 1.03-1.07, t90 1.12-1.14, RMS and peak errors 0.82-1.14,
    overshoot 40-46 % vs 46 %;
  MIT: rise time 0.83-0.84, t90 1.28, RMS velocity errors 1.47-1.60, position errors
    0.78-1.05, overshoot 30 % or 67 % vs 60 %: the MIT reply's 12-bit velocity moves in codes
    of 0.037 rad/s (ak80-6-v2 preset, ±76 rad/s), 37 % of the 0.1 rad/s step, so the peak
    that sets the overshoot jumps by 37 points with sub-code timing differences.
So:
- ODrive's rise time within 30 % (ratio 0.7-1.3): over twice the largest deviation seen
  (7 %);
- MIT's rise time within a factor of 2 (0.5-2): the 10 % and 90 % crossings are the first and
  third 0.037 rad/s velocity codes, so sub-code timing moves each by part of the 4 ms period
  (VM / in-process 0.82 in most runs, 0.58 in one: 4.8 vs 8.3 ms);
- t90, RMS and peak errors within a factor of 2 either way (ratio 0.5-2), above MIT's 1.6;
  a loop that misses deadlines or loses feedback is off by a factor of 10-100 (seen in plain
  TCG, where 40-80 % of the deadlines were missed);
- MIT's steady-state RMS velocity error within a factor of 3: once the step has settled, the
  error is the reply's velocity dithering between neighbouring 0.037 rad/s codes, and how often
  it dithers depends on sub-code timing (VM / in-process 1.88 and 2.00 in two CI runs, 0.026
  and 0.028 rad/s: under one code);
- overshoot within 25 points for ODrive (6 seen), 80 for MIT (two velocity codes and a margin);
- Damiao (MIT mode with Damiao's replies, enable/disable instead of enter/exit) is held to
  MIT's bounds: its reply packs the velocity in the same 12 bits;
- loop timing: at least 95 % of the cycles, at most 2 % missed deadlines, no fault.
"""

import argparse
import json
import math
import pathlib
import sys

RATIO_TIGHT = (0.7, 1.3)
RATIO_LOOSE = (0.5, 2.0)
# Steady-state velocity error, per profile (see above).
STEADY_VEL_RATIO = {
    "odrive": RATIO_LOOSE,
    "odrive-v3": RATIO_LOOSE,
    "mit": (0.5, 3.0),
    "damiao": (0.5, 3.0),
}
# Rise time, per profile (see above).
RISE_TIME_RATIO = {
    "odrive": RATIO_TIGHT,
    "odrive-v3": RATIO_TIGHT,
    "mit": RATIO_LOOSE,
    "damiao": RATIO_LOOSE,
}
# Overshoot tolerance in percentage points, per profile (see above).
OVERSHOOT_PP = {"odrive": 25.0, "odrive-v3": 25.0, "mit": 80.0, "damiao": 80.0}
# The MIT-mode profiles, with the names of their enter and exit frames in `gateway decode`.
MIT_MODES = {
    "mit": ("Enter_Motor_Mode", "Exit_Motor_Mode"),
    "damiao": ("Enable", "Disable"),
}
MIN_CYCLE_SHARE = 0.95
MAX_MISSED_SHARE = 0.02
# Streaming must carry this share of the expected commands and feedback messages.
MIN_STREAM_SHARE = 0.9
# The node under test (--node).
NODE = 1

STEP_METRICS = [
    ("rise_time_s", "ratio", RISE_TIME_RATIO),  # per profile
    ("t90_s", "ratio", RATIO_LOOSE),
    ("overshoot_pct", "diff", OVERSHOOT_PP),  # per profile
    ("rms_vel_error_rad_s", "ratio", RATIO_LOOSE),
    ("steady_rms_vel_error_rad_s", "ratio", STEADY_VEL_RATIO),  # per profile
    ("rms_pos_error_rad", "ratio", RATIO_LOOSE),
]
SINE_METRICS = [
    ("rms_pos_error_rad", "ratio", RATIO_LOOSE),
    ("rms_vel_error_rad_s", "ratio", RATIO_LOOSE),
    ("max_abs_pos_error_rad", "ratio", RATIO_LOOSE),
    ("max_abs_vel_error_rad_s", "ratio", RATIO_LOOSE),
]
# The MIT zero command: position, velocity and torque at their mid codes, kp = kd = 0.
MIT_ZERO_COMMAND = "7FFF7FF0000007FF"


class Checks:
    """Collects named pass/fail results and prints each as it comes."""

    def __init__(self):
        self.failed = []
        self.count = 0

    def check(self, name, ok, detail=""):
        self.count += 1
        print(f"  {'ok  ' if ok else 'FAIL'} {name}{': ' + detail if detail else ''}")
        if not ok:
            self.failed.append(name)
        return ok


def load_json(path, checks):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        checks.check(f"read {path.name}", False, str(error))
        return None


# The gateway asks every ODrive for Get_Version (id node<<5, remote frame) before a run, to
# tell its firmware; fw 0.5 has no such message, so in a fw 0.5 log these requests, at most
# one per heartbeat until three heartbeats went unanswered, do not decode.
DETECTION_REQUESTS_MAX = 3


def is_detection_request(record):
    return record.get("error", "").startswith(f"{NODE << 5:03X}#R:")


def load_records(path, checks, profile=None):
    """The decoded candump log: one JSON object per frame; an error object fails the check
    (in a fw 0.5 log, except the firmware detection's Get_Version requests)."""
    try:
        lines = path.read_text().splitlines()
    except OSError as error:
        checks.check(f"read {path.name}", False, str(error))
        return None
    records = [json.loads(line) for line in lines if line.strip()]
    if profile == "odrive-v3":
        asked = [r for r in records if is_detection_request(r)]
        checks.check(
            f"{path.name}: firmware detection: {len(asked)} Get_Version requests, none answered",
            1 <= len(asked) <= DETECTION_REQUESTS_MAX
            and not any(r.get("message") == "Get_Version" for r in records),
            f"expected 1-{DETECTION_REQUESTS_MAX}",
        )
        records = [r for r in records if not is_detection_request(r)]
    errors = [r for r in records if "error" in r]
    checks.check(
        f"{path.name}: {len(records)} frames decode",
        bool(records) and not errors,
        f"first error {errors[0]}" if errors else "",
    )
    strangers = [r for r in records if r.get("node") != NODE]
    checks.check(
        f"{path.name}: every frame is to or from node {NODE}",
        not strangers,
        f"{len(strangers)} others, first {strangers[0]}" if strangers else "",
    )
    return records


def check_statuses(results, profiles, modules, checks):
    statuses = {}
    try:
        for line in (results / "status.txt").read_text().splitlines():
            name, code = line.split()
            statuses[name] = int(code)
    except (OSError, ValueError) as error:
        checks.check("read status.txt", False, str(error))
        return
    expected = [f"insmod.{m}" for m in modules] + ["vcan-up", "unit-socketcan", "system-tests"]
    for p in profiles:
        expected += [
            f"{p}.{s}"
            for s in (
                "vcan-up",
                "sim-node-started",
                "step",
                "sine",
                "cansend",
                "sim-node-alive",
                "sim-node-exit",
            )
        ]
    for name in expected:
        code = statuses.get(name)
        checks.check(
            f"VM step {name} exit 0",
            code == 0,
            "never ran" if code is None else ("" if code == 0 else f"exit {code}"),
        )


def check_unit_tests(results, checks):
    """The gateway's SocketCAN unit tests ran in the VM, the vcan0 loopback among them."""
    try:
        text = (results / "unit-socketcan.txt").read_text()
    except OSError as error:
        checks.check("read unit-socketcan.txt", False, str(error))
        return
    for test in ("vcan0_loopback", "vcan0_opens_or_explains_why_not"):
        checks.check(
            f"gateway unit test bus::socketcan::tests::{test} passed on vcan0",
            f"bus::socketcan::tests::{test} ... ok" in text,
        )


def check_system_tests(results, filters, checks):
    """The system tests' vcan scenarios ran in the VM: one passed test per filter, none failed."""
    try:
        text = (results / "system-tests.txt").read_text()
    except OSError as error:
        checks.check("read system-tests.txt", False, str(error))
        return
    for name in filters:
        checks.check(
            f"system test *{name}* passed over vcan0",
            any(line.startswith("test ") and name in line and line.endswith(" ... ok")
                for line in text.splitlines()),
        )
    checks.check("no system test failed over vcan0", " FAILED" not in text and "test result: ok." in text)


def compare_metrics(profile, experiment, vm, ref, rate_hz, checks, summary):
    label = f"{profile} {experiment}"
    if vm is None or ref is None:
        return
    checks.check(f"{label}: no fault (VM)", vm.get("fault") is None, str(vm.get("fault")))
    checks.check(f"{label}: no fault (in-process)", ref.get("fault") is None, str(ref.get("fault")))
    timing = vm.get("timing") or {}
    duration_s = (vm.get("parameters") or {}).get("duration_s", 0.0)
    expected_cycles = rate_hz * duration_s
    cycles = timing.get("cycles", 0)
    missed = timing.get("missed_deadlines", math.inf)
    checks.check(
        f"{label}: {cycles} cycles of {expected_cycles:.0f}",
        cycles >= MIN_CYCLE_SHARE * expected_cycles,
    )
    checks.check(
        f"{label}: {missed} missed deadlines",
        missed <= MAX_MISSED_SHARE * max(cycles, 1),
        f"limit {MAX_MISSED_SHARE:.0%} of the cycles",
    )
    vm_metrics = vm.get("metrics") or {}
    ref_metrics = ref.get("metrics") or {}
    rows = summary.setdefault(label, {})
    for key, kind, bound in STEP_METRICS if experiment == "step" else SINE_METRICS:
        a, b = vm_metrics.get(key), ref_metrics.get(key)
        rows[key] = {"vm": a, "in_process": b}
        if not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
            checks.check(f"{label}: {key}", False, f"VM {a}, in-process {b}: missing")
            continue
        if isinstance(bound, dict):
            bound = bound[profile]
        if kind == "ratio":
            ratio = a / b if b else math.inf
            ok = bound[0] <= ratio <= bound[1]
            detail = f"VM {a:.4g} vs in-process {b:.4g}: ratio {ratio:.2f}, allowed {bound[0]}-{bound[1]}"
        else:
            ok = abs(a - b) <= bound
            detail = f"VM {a:.4g} vs in-process {b:.4g}: differ by {abs(a - b):.1f}, allowed {bound}"
        checks.check(f"{label}: {key}", ok, detail)
    rows["timing"] = {
        "cycles": cycles,
        "missed_deadlines": missed,
        "feedback_to_command_latency_p50_us": (timing.get("feedback_to_command_latency") or {}).get("p50_us"),
        "period_jitter_p99_us": (timing.get("period_jitter") or {}).get("p99_us"),
    }


def first(records, start, predicate):
    """Index of the first record at or after `start` that satisfies `predicate`, or None."""
    for i in range(start, len(records)):
        if predicate(records[i]):
            return i
    return None


def named(message, **fields):
    """A data frame (not a request) of `message` to or from NODE whose fields include `fields`."""

    def predicate(record):
        if record.get("message") != message or record.get("request") or record.get("node") != NODE:
            return False
        return all((record.get("fields") or {}).get(k) == v for k, v in fields.items())

    return predicate


def check_order(label, records, steps, checks):
    """`steps` is [(name, predicate)]: each must occur after the previous one. Returns the indices."""
    indices = []
    at = 0
    for name, predicate in steps:
        i = None if at is None else first(records, at, predicate)
        checks.check(
            f"{label}: {name}",
            i is not None,
            f"frame {records[i]['line']}" if i is not None else "missing (or out of order)",
        )
        indices.append(i)
        at = None if i is None else i + 1
    return indices


def heartbeat_states(records, start, end):
    return {
        (r.get("fields") or {}).get("axis_state")
        for r in records[start:end]
        if r.get("message") == "Heartbeat"
    }


def check_odrive_log(label, records, cycles_expected, feedback_expected, checks):
    clear, mode, limits, closed, torque, idle = check_order(
        label,
        records,
        [
            ("start-up Clear_Errors", named("Clear_Errors")),
            ("start-up Set_Controller_Mode TORQUE_CONTROL", named("Set_Controller_Mode", control_mode="TORQUE_CONTROL")),
            ("start-up Set_Limits", named("Set_Limits")),
            ("start-up Set_Axis_State CLOSED_LOOP_CONTROL", named("Set_Axis_State", axis_state="CLOSED_LOOP_CONTROL")),
            ("streaming Set_Input_Torque", named("Set_Input_Torque")),
            ("safe stop Set_Axis_State IDLE", named("Set_Axis_State", axis_state="IDLE")),
        ],
        checks,
    )
    if None in (clear, mode, limits, closed, torque, idle):
        return
    window = records[closed:idle]
    torques = [r for r in window if named("Set_Input_Torque")(r)]
    encoder = [r for r in window if named("Get_Encoder_Estimates")(r)]
    checks.check(
        f"{label}: {len(torques)} Set_Input_Torque while closed loop",
        len(torques) >= MIN_STREAM_SHARE * cycles_expected,
        f"at least {MIN_STREAM_SHARE * cycles_expected:.0f} expected",
    )
    checks.check(
        f"{label}: torque commands vary",
        len({r["fields"].get("torque_nm") for r in torques}) > 10,
    )
    checks.check(
        f"{label}: {len(encoder)} Get_Encoder_Estimates feedback frames while closed loop",
        len(encoder) >= MIN_STREAM_SHARE * feedback_expected,
        f"at least {MIN_STREAM_SHARE * feedback_expected:.0f} expected",
    )
    speeds = [abs(r["fields"].get("vel_turn_s") or 0.0) for r in encoder]
    checks.check(
        f"{label}: the encoder reports motion",
        bool(speeds) and max(speeds) > 0.1,
        f"max |vel| {max(speeds, default=0):.3f} turn/s",
    )
    checks.check(
        f"{label}: heartbeat reports CLOSED_LOOP_CONTROL while streaming",
        "CLOSED_LOOP_CONTROL" in heartbeat_states(records, closed, idle),
    )
    last = torques[-1]["fields"].get("torque_nm") if torques else None
    checks.check(f"{label}: safe stop Set_Input_Torque 0 before IDLE", last == 0.0, f"last torque {last}")
    later = first(records, idle, named("Set_Input_Torque"))
    checks.check(
        f"{label}: no Set_Input_Torque after IDLE",
        later is None,
        f"frame {records[later]['line']}" if later is not None else "",
    )
    checks.check(
        f"{label}: heartbeat reports IDLE after the stop",
        "IDLE" in heartbeat_states(records, idle, len(records)),
    )


def raw_data(raw_lines, record):
    """The data hex of the candump -L line that `record` decodes (its 1-based `line`)."""
    line = raw_lines[record["line"] - 1] if 0 < record["line"] <= len(raw_lines) else ""
    return line.rsplit("#", 1)[-1].strip().upper()


def check_mit_log(label, profile, records, raw_lines, cycles_expected, checks):
    enter_name, exit_name = MIT_MODES[profile]
    enter, command, exit_ = check_order(
        label,
        records,
        [
            (f"start-up {enter_name}", named(enter_name)),
            ("streaming Command", named("Command")),
            (f"safe stop {exit_name}", named(exit_name)),
        ],
        checks,
    )
    if None in (enter, command, exit_):
        return
    window = records[enter:exit_]
    commands = [r for r in window if named("Command")(r)]
    replies = [r for r in window if named("Reply")(r) and r["fields"].get("motor_id") == NODE]
    checks.check(
        f"{label}: {len(commands)} Command frames in motor mode",
        len(commands) >= MIN_STREAM_SHARE * cycles_expected,
        f"at least {MIN_STREAM_SHARE * cycles_expected:.0f} expected",
    )
    checks.check(
        f"{label}: {len(replies)} Reply feedback frames from motor {NODE}",
        len(replies) >= MIN_STREAM_SHARE * len(commands) and len(replies) > 0,
        f"expected one per command ({len(commands)})",
    )
    checks.check(
        f"{label}: torque commands vary",
        len({r["fields"].get("torque_ff_nm") for r in commands}) > 10,
    )
    speeds = [abs(r["fields"].get("vel_rad_s") or 0.0) for r in replies]
    checks.check(
        f"{label}: the replies report motion",
        bool(speeds) and max(speeds) > 0.05,
        f"max |vel| {max(speeds, default=0):.3f} rad/s",
    )
    last = raw_data(raw_lines, commands[-1]) if commands else None
    checks.check(
        f"{label}: safe stop zero Command ({MIT_ZERO_COMMAND}) before {exit_name}",
        last == MIT_ZERO_COMMAND,
        f"last command {last}",
    )
    later = first(records, exit_, named("Command"))
    checks.check(
        f"{label}: no Command after {exit_name}",
        later is None,
        f"frame {records[later]['line']}" if later is not None else "",
    )


def check_cansend(profile, records, checks):
    label = f"{profile} cansend"
    if profile in MIT_MODES:
        enter_name = MIT_MODES[profile][0]
        request = first(records, 0, named(enter_name))
        answer = None if request is None else first(
            records, request + 1, lambda r: named("Reply")(r) and r["fields"].get("motor_id") == NODE
        )
        what = enter_name, f"Reply from motor {NODE}"
    else:
        request = first(
            records,
            0,
            lambda r: r.get("message") == "Get_Bus_Voltage_Current" and r.get("rtr") and r.get("node") == NODE,
        )
        answer = None if request is None else first(
            records,
            request + 1,
            lambda r: named("Get_Bus_Voltage_Current")(r) and (r["fields"].get("voltage_v") or 0) > 0,
        )
        before = first(records, 0, named("Get_Bus_Voltage_Current"))
        checks.check(
            f"{label}: no Get_Bus_Voltage_Current before the request (cyclic off)",
            before is None or (request is not None and before > request),
        )
        what = "Get_Bus_Voltage_Current RTR", "Get_Bus_Voltage_Current answer"
    checks.check(f"{label}: request {what[0]} on the bus", request is not None)
    checks.check(
        f"{label}: sim-node answers with {what[1]}",
        answer is not None,
        json.dumps(records[answer]) if answer is not None else "no answer",
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=pathlib.Path, required=True)
    parser.add_argument("--reference", type=pathlib.Path, required=True)
    parser.add_argument("--profiles", nargs="+", required=True)
    parser.add_argument("--system-tests", nargs="+", required=True)
    parser.add_argument("--modules", nargs="+", required=True)
    parser.add_argument("--node", type=int, required=True)
    parser.add_argument("--rate-hz", type=float, required=True)
    parser.add_argument("--feedback-period-s", type=float, required=True)
    parser.add_argument("--summary", type=pathlib.Path, required=True)
    args = parser.parse_args()
    global NODE
    NODE = args.node

    checks = Checks()
    summary = {}
    print("VM steps:")
    check_statuses(args.results, args.profiles, args.modules, checks)
    check_unit_tests(args.results, checks)
    check_system_tests(args.results, args.system_tests, checks)
    for profile in args.profiles:
        for experiment in ("step", "sine"):
            print(f"{profile} {experiment}: metrics, VM over vcan0 vs in-process:")
            vm = load_json(args.results / f"{profile}-{experiment}.json", checks)
            ref = load_json(args.reference / f"{profile}-{experiment}.json", checks)
            compare_metrics(profile, experiment, vm, ref, args.rate_hz, checks, summary)
            print(f"{profile} {experiment}: candump -L log, decoded:")
            records = load_records(
                args.results / f"{profile}-{experiment}.decoded.jsonl", checks, profile
            )
            if records is None or vm is None:
                continue
            duration_s = (vm.get("parameters") or {}).get("duration_s", 0.0)
            label = f"{profile} {experiment} log"
            if profile in MIT_MODES:
                raw_lines = (args.results / f"{profile}-{experiment}.log").read_text().splitlines()
                check_mit_log(label, profile, records, raw_lines, args.rate_hz * duration_s, checks)
            else:
                feedback = duration_s / args.feedback_period_s
                check_odrive_log(label, records, args.rate_hz * duration_s, feedback, checks)
        print(f"{profile} cansend: candump -L log, decoded:")
        records = load_records(args.results / f"{profile}-cansend.decoded.jsonl", checks)
        if records is not None:
            check_cansend(profile, records, checks)
    args.summary.write_text(json.dumps(summary, indent=1) + "\n")
    passed = checks.count - len(checks.failed)
    print(f"vcan: {passed} passed, {len(checks.failed)} failed")
    if checks.failed:
        shown = "; ".join(checks.failed[:8]) + ("; …" if len(checks.failed) > 8 else "")
        print(f"failed: {shown}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
