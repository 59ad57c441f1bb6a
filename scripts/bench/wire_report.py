#!/usr/bin/env python3
"""Table, p99 ratios and wire_latency.json for scripts/bench/wire_latency.sh.

Reads DIR/runs.jsonl (one line per run) with each run's NAME.wire.json (wire_latency.py) and
NAME.loop.json (the gateway's --json, or the --json of peer_loop.py / the wire_floor example).
Every cycle counts in the percentiles (an unanswered one at the time to the next command).
Ratios per scheduling class and load: the python loop's wire p99 over the gateway's, against
the targets >= 4 idle and >= 2 with a hog (exits 1 if one is missed), and the gateway's wire
p99 over the floor's (the bare receive->send echo: what the transport alone costs; no target).
"""
import argparse
import json
import os
import sys

TARGETS = {"idle": 4.0, "hog": 2.0}


def read_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def summarise(directory, entry):
    name = entry["name"]
    wire = read_json(os.path.join(directory, f"{name}.wire.json")) or []
    wire = max(wire, key=lambda r: r["count"]) if wire else {}
    loop = read_json(os.path.join(directory, f"{name}.loop.json")) or {}
    if entry["loop"] == "gateway":
        lat = (loop.get("timing") or {}).get("feedback_to_command_latency") or {}
        own = (lat.get("p50_us"), lat.get("p99_us"))
        rms = (loop.get("metrics") or {}).get("rms_pos_error_rad")
    else:
        lat = loop.get("recv_to_send_us") or {}
        own = (lat.get("p50"), lat.get("p99"))
        rms = loop.get("rms_pos_error_rad")
    return dict(entry, wire_count=wire.get("count", 0), wire_p50_us=wire.get("p50_us"),
                wire_p99_us=wire.get("p99_us"), wire_p999_us=wire.get("p999_us"),
                wire_max_us=wire.get("max_us"), answered_p99_us=wire.get("answered_p99_us"),
                unpaired_commands=wire.get("unpaired_commands"),
                unanswered_cycles=wire.get("unanswered_cycles"),
                unanswered_batched=wire.get("unanswered_batched_by_server"),
                split_commands=wire.get("commands_between_cycle_frames"),
                last_frame_p50_us=wire.get("last_frame_to_command_p50_us"),
                last_frame_p99_us=wire.get("last_frame_to_command_p99_us"),
                capture_gaps=wire.get("capture_gaps"),
                own_p50_us=own[0], own_p99_us=own[1], rms_pos_error_rad=rms,
                fault=loop.get("fault", "no result"))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--info", default="")
    args = ap.parse_args()
    with open(os.path.join(args.dir, "runs.jsonl"), encoding="utf-8") as f:
        entries = [json.loads(line) for line in f if line.strip()]
    rows = [summarise(args.dir, e) for e in entries]

    def num(v, w, d=1):
        return f"{'-':>{w}}" if v is None else f"{v:>{w}.{d}f}"

    print(args.info)
    print(f"{'run':<22}{'rc':>3}{'load1':>6}{'p50':>8}{'p99':>8}{'p99.9':>9}{'max':>9}  {'unanswered (batched)':<22}"
          f"{'answ p99':>9}{'unpair':>7}{'split':>6}{'own p50':>8}{'own p99':>8}{'rms pos':>10}  fault")
    print(f"{'':<22}{'':>3}{'':>6}{'wire µs':>8}{'wire µs':>8}{'wire µs':>9}{'wire µs':>9}  {'':<22}"
          f"{'µs':>9}{'':>7}{'':>6}{'µs':>8}{'µs':>8}{'rad':>10}")
    for r in rows:
        unanswered = ("-" if r["unanswered_cycles"] is None else
                      f"{r['unanswered_cycles']} of {r['wire_count']} ({r['unanswered_batched']})")
        print(f"{r['name']:<22}{r['rc']:>3}{num(r['load1_before'], 6, 2)}"
              f"{num(r['wire_p50_us'], 8)}{num(r['wire_p99_us'], 8)}{num(r['wire_p999_us'], 9)}"
              f"{num(r['wire_max_us'], 9)}  {unanswered:<22}{num(r['answered_p99_us'], 9)}"
              f"{r['unpaired_commands'] if r['unpaired_commands'] is not None else '-':>7}"
              f"{r['split_commands'] if r['split_commands'] is not None else '-':>6}"
              f"{num(r['own_p50_us'], 8)}{num(r['own_p99_us'], 8)}{num(r['rms_pos_error_rad'], 10, 6)}"
              f"  {r['fault'] or '-'}")
    for r in rows:
        if r["split_commands"] and r["wire_count"] and r["split_commands"] > 0.1 * r["wire_count"]:
            print(f"note: {r['name']}: {r['split_commands']} of {r['wire_count']} commands left between a"
                  " cycle's encoder and Iq frames (the loop paired the Iq of one cycle with the encoder"
                  f" of the next); from its latest frame: p50 {r['last_frame_p50_us']:.1f} µs,"
                  f" p99 {r['last_frame_p99_us']:.1f} µs")
    print("(p50/p99/max over every cycle; unanswered: cycles that got no command before the next"
          " cycle's feedback, counted at the time from their feedback to the next command;"
          " batched: those the server sent in one packet with the next cycle's (no loop could"
          " answer in between);"
          " answ p99: the answered cycles alone, for reference; split: commands sent between a"
          " cycle's two feedback frames; own: the loop's own receive-to-send figure — the"
          " gateway's timing.feedback_to_command_latency, the others' recv-to-send)")

    # Ratios python / gateway (against the targets) and gateway / floor, per class and load.
    ratios, ok = [], True
    by = {(r["sched"], r["load"], r["loop"]): r for r in rows}
    print()
    for sched in dict.fromkeys(r["sched"] for r in rows):
        for load in ("idle", "hog"):
            g = by.get((sched, load, "gateway"))
            if not g:
                continue
            for other in ("python", "floor"):
                o = by.get((sched, load, other))
                if not o:
                    continue
                # python / gateway: how much lower the gateway is; gateway / floor: how far
                # above the bare transport it is.
                slow, fast = (o, g) if other == "python" else (g, o)
                target = TARGETS[load] if other == "python" else None
                if slow["wire_p99_us"] and fast["wire_p99_us"]:
                    ratio = slow["wire_p99_us"] / fast["wire_p99_us"]
                    ratio50 = slow["wire_p50_us"] / fast["wire_p50_us"]
                    passed = target is None or ratio >= target
                    detail = (f"{slow['loop']} p99 {slow['wire_p99_us']:.1f} µs / {fast['loop']} p99"
                              f" {fast['wire_p99_us']:.1f} µs = {ratio:.2f}"
                              f"{f' (target >= {target:g})' if target else ''}; p50 ratio {ratio50:.2f};"
                              f" unanswered {g['unanswered_cycles']} of {g['wire_count']} (gateway),"
                              f" {o['unanswered_cycles']} of {o['wire_count']} ({other})")
                else:
                    ratio, ratio50, passed, detail = None, None, False, "a run has no wire data"
                for run in (g, o):
                    if run["rc"] != 0:
                        passed = False
                        detail += (f"; NOT COMPARABLE: {run['loop']} stopped after {run['wire_count']}"
                                   f" cycles ({run['fault']})")
                ok &= passed
                verdict = ("PASS" if passed else "FAIL") if target else ("INFO" if passed else "FAIL")
                label = f"{sched} {load} ({other}: {o['loop_sched']})"
                print(f"{verdict}  {label}: {detail}")
                ratios.append({"sched": sched, "load": load, "ratio": f"{slow['loop']}/{fast['loop']}",
                               "other_sched": o["loop_sched"], "p99_ratio": ratio,
                               "p50_ratio": ratio50, "target": target, "pass": passed})
    ok &= bool(ratios)
    path = os.path.join(args.dir, "wire_latency.json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"benchmark": "wire_latency", "info": args.info, "runs": rows, "ratios": ratios,
                   "pass": ok}, f, indent=2)
    print(f"\nwrote {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
