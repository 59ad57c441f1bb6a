#!/usr/bin/env python3
"""The docs' tables that come from deterministic commands, generated from their `--json`.

Every table here comes from `gateway` on the embedded simulated joint (`--bus sim`, virtual
time), so it is the same on every machine and every run. In a doc each sits between
`<!-- table:NAME begin -->` and `<!-- table:NAME end -->`.

    scripts/docs/tables.py --write   runs the commands and rewrites the tables in the docs
    scripts/docs/tables.py --check   exits 1, with a diff naming doc and table, where a
                                     committed table differs from what the code produces

The binary is $GATEWAY, else target/release/gateway (under $CARGO_TARGET_DIR if set).
"""

import argparse
import difflib
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TABLES = []  # (doc, name, render)


def table(doc, name):
    def register(render):
        TABLES.append((doc, name, render))
        return render

    return register


class Gateway:
    """Runs `gateway … --json --quiet`, `jobs` at a time and each distinct command once."""

    def __init__(self, binary, scratch, jobs):
        self.binary, self.scratch = binary, Path(scratch)
        self.pool, self.runs, self.lock = ThreadPoolExecutor(jobs), {}, threading.Lock()

    def config(self, name, text):
        """A configuration file in the scratch directory, for `--config`."""
        path = self.scratch / name
        path.write_text(text)
        return str(path)

    def start(self, *args):
        with self.lock:
            if args not in self.runs:
                self.runs[args] = self.pool.submit(self.run, args)
            return self.runs[args]

    def __call__(self, *args):
        return self.start(*args).result()

    def all(self, *commands):
        """Several commands' outputs, the commands run side by side."""
        return [run.result() for run in [self.start(*c) for c in commands]]

    def run(self, args):
        command = [self.binary, *args, "--json", "--quiet"]
        done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
        # compare exits 2 when a run with the right model stopped; its JSON says which.
        if done.returncode not in (0, 2) or not done.stdout.strip():
            raise RuntimeError(f"{' '.join(command)}: exit {done.returncode}\n{done.stderr}")
        return json.loads(done.stdout)


def num(x, digits):
    """`x` to `digits` decimals, with a real minus sign ("−0.8"), "-" for none."""
    if x is None:
        return "-"
    text = f"{x:.{digits}f}"
    return text.replace("-", "−") if text.strip("-0.") else text.lstrip("-")


def pct(x):
    return f"{num(x, 1)} %"


def markdown(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def row(report, case, mode):
    return next(r for r in report["rows"] if r["case"] == case and r["mode"] == mode)


# --- docs/results.md ----------------------------------------------------------------------

COMPARE_HEADER = ["case", "mode", "rise ms", "gain ms", "rms vel", "vel %", "rms pos", "pos %",
                  "comp rmse", "obs rmse", "model est"]


def compare_table(report, cases, modes):
    rows = []
    for r in report["rows"]:
        if r["case"] not in cases or r["mode"] not in modes:
            continue
        rise = None if r["rise_time_s"] is None else r["rise_time_s"] * 1e3
        rows.append([
            f"`{r['case']}`", f"`{r['mode']}`", num(rise, 1), num(r["rise_time_gain_ms"], 1),
            num(r["rms_vel_error_rad_s"], 5), num(r["vel_improvement_pct"], 1),
            num(r["rms_pos_error_rad"], 6), num(r["pos_improvement_pct"], 1),
            num(r["compensation_rmse_nm"], 3), num(r["observer_rmse_nm"], 3),
            num(r["model_estimate_rmse_nm"], 3) + (" STOPPED" if r["fault"] else ""),
        ])
    return markdown(COMPARE_HEADER, rows)


@table("docs/results.md", "compare")
def _(gw):
    report = gw("compare")["result"]
    return compare_table(report, ["step-0.1", "step-1.0", "sine-low", "sine-high"],
                         ["none", "model", "model+observer", "observer", "observer+", "drive"])


def gap(a, b):
    """`a − b` as the difference of the values shown (to one decimal)."""
    return round(a, 1) - round(b, 1)


def points(x):
    """A difference of percentages, signed: "+5.0", "−0.8"."""
    text = num(x, 1)
    return "+" + text if x > 0 and text != "0.0" else text


def signed(x):
    return points(x) + " %"


@table("docs/results.md", "targets")
def _(gw):
    report = gw("compare")["result"]

    def v(case, mode, field="vel_improvement_pct"):
        return row(report, case, mode)[field]

    def rmse(case, mode):
        return v(case, mode, "compensation_rmse_nm")

    def gain(case, mode):
        return num(v(case, mode, "rise_time_gain_ms"), 1)

    low, high = rmse("sine-low", "observer+"), rmse("sine-high", "observer")
    rows = [
        ["low-velocity sinusoid improvement, no payload, ≥ 50 %", "33.1 %",
         f"observer {pct(v('sine-low', 'observer'))}, observer+ {pct(v('sine-low', 'observer+'))}",
         "`gateway compare` (`sine-low`)"],
        ["low-velocity sinusoid improvement, 2 kg payload, ≥ 25 %", "9.8 %",
         f"observer {pct(v('sine-low-payload', 'observer'))}, "
         f"observer+ {pct(v('sine-low-payload', 'observer+'))}",
         "`gateway compare` (`sine-low-payload`)"],
        ["high velocity never worse than none", "−1.2 % / −3.0 %",
         ", ".join(f"{signed(v('sine-high', m))} / {signed(v('sine-high-payload', m))} ({m})"
                   for m in ("observer", "observer+")),
         "`gateway compare` (`sine-high`, `sine-high-payload`)"],
        ["observer RMSE ≤ ½ the Coulomb+viscous model's, sinusoid with reversals", '"more accurate"',
         f"low velocity: observer+ {num(low, 3)} N·m vs model {num(rmse('sine-low', 'model'), 3)} N·m "
         f"(its own run) and {num(v('sine-low', 'observer+', 'model_estimate_rmse_nm'), 3)} N·m "
         f"(same motion); {'met' if high <= rmse('sine-high', 'model') / 2 else '**not met**'} at high "
         f"velocity: observer {num(high, 3)} vs model {num(rmse('sine-high', 'model'), 3)} N·m",
         "`gateway compare` (`sine-low`, `sine-high`)"],
        ["low-velocity step faster by ≥ 6–10 ms", "6–10 ms",
         f"observer {gain('step-0.1', 'observer')} ms (0.1 rad/s), {gain('step-0.05', 'observer')} ms "
         f"(0.05 rad/s); observer+ {gain('step-0.1', 'observer+')} / {gain('step-0.05', 'observer+')} ms",
         "`gateway compare` (`step-0.1`, `step-0.05`)"],
        ["criterion benchmarks of one observer + controller cycle", "—",
         "see [Performance](performance.md)", "`cargo bench -p canjoint-gateway --bench cycle`"],
    ]
    return markdown(["target", "paper", "reached", "command"], rows)


@table("docs/results.md", "tune")
def _(gw):
    report = gw("tune")["result"]
    rows = [[num(r["k_mu_per_s"], 0), num(r["k_mu_t"], 3),
             num(None if r["rise_time_s"] is None else r["rise_time_s"] * 1e3, 1),
             num(r["estimate_noise_nm"], 3), num(r["friction_level_nm"], 3),
             "yes" if r["admissible"] else "no"] for r in report["ladder"]]
    header = ["K_μ, s⁻¹", "K_μ·T", "rise ms", "noise, N·m", "friction level, N·m", "admissible"]
    chosen = (f"On the {num(report['step_velocity_rad_s'], 1)} rad/s step it chooses "
              f"K_μ = {num(report['chosen_k_mu_per_s'], 0)} s⁻¹: {report['reason']}.")
    return markdown(header, rows) + "\n\n" + chosen


@table("docs/results.md", "realistic")
def _(gw):
    report = gw("compare", "--realistic")["result"]
    return compare_table(report, ["step-0.1", "step-1.0", "sine-low", "sine-high", "step-1.0-payload",
                                  "sine-low-payload", "sine-high-payload"],
                         ["none", "model", "model+observer", "observer"])


# docs/results.md's warm.toml.
WARM = """\
[friction_model]
coulomb_nm = 2.76
viscous_nm_s_per_rad = 0.7
"""


def met(ok):
    return "met" if ok else "**not met**"


@table("docs/results.md", "realistic-targets")
def _(gw):
    real = gw("compare", "--realistic")["result"]
    plain = gw("compare")["result"]
    pll320 = gw("compare", "--config", gw.config("pll320.toml", pll(320)))["result"]
    warm = gw("compare", "--realistic", "--config", gw.config("warm.toml", WARM))["result"]
    floor = floors(gw)

    def v(case, mode="model+observer", report=real, field="vel_improvement_pct"):
        return row(report, case, mode)[field]

    def lead(case):
        return gap(v(case), v(case, "model"))

    def rmse(case, mode="model+observer", report=real):
        return v(case, mode, report, "compensation_rmse_nm")

    def span(values):
        return f"{num(min(values), 3)}–{num(max(values), 3)}"

    def verdict(cases):
        """Whether `model+observer` leads the model by 20 points on all of `cases`; if not, the
        ceilings of those where the target lies above what removing all friction would give."""
        short = [c for c in cases if lead(c) < 20]
        above = [f"{pct(ceiling(real, floor, c))} on {c}" for c in short
                 if v(c, "model") + 20 > ceiling(real, floor, c)]
        why = f" (above what removing all friction would give: {', '.join(above)}; see below)"
        return met(not short) + (why if above else "")

    steps = ["step-0.05", "step-0.1", "step-0.05-payload", "step-0.1-payload"]
    step_leads = [lead(c) for c in steps]
    low_rmse_ok = all(rmse(c) <= rmse(c, "model") / 2 for c in ["sine-low", "sine-low-payload", *steps])
    ratio = rmse("sine-high") / rmse("sine-high", "model")
    default_ratio = rmse("sine-high", report=plain) / rmse("sine-high", "model", plain)
    fast_320 = rmse("sine-high", report=pll320) <= rmse("sine-high", "model", pll320)
    worst = min((r for r in plain["rows"] if r["mode"] == "model+observer"),
                key=lambda r: r["vel_improvement_pct"])
    rows = [
        ["best variant beats the model by ≥ 20 points of velocity improvement, low velocity",
         f"sinusoid: `model+observer` {points(lead('sine-low'))} ({num(v('sine-low'), 1)} vs "
         f"{pct(v('sine-low', 'model'))}), with payload {points(lead('sine-low-payload'))} "
         f"({num(v('sine-low-payload'), 1)} vs {pct(v('sine-low-payload', 'model'))}); steps (whose RMS "
         f"error is mostly the step itself): {points(min(step_leads))} to {points(max(step_leads))} "
         "at 0.05 and 0.1 rad/s",
         f"sinusoid {verdict(['sine-low', 'sine-low-payload'])}, steps {verdict(steps)}"],
        ["the same at high velocity",
         f"sine-high {points(lead('sine-high'))} ({num(v('sine-high'), 1)} vs "
         f"{pct(v('sine-high', 'model'))}), with payload {points(lead('sine-high-payload'))}; "
         f"step-1.0 {points(lead('step-1.0'))}",
         verdict(["sine-high", "sine-high-payload", "step-1.0"])],
        ["friction RMSE ≤ ½ the model's, low velocity",
         f"sinusoid {num(rmse('sine-low'), 3)} vs {num(rmse('sine-low', 'model'), 3)} N·m, with payload "
         f"{num(rmse('sine-low-payload'), 3)} vs {num(rmse('sine-low-payload', 'model'), 3)} N·m; steps "
         f"{span([rmse(c) for c in steps])} vs {span([rmse(c, 'model') for c in steps])} N·m",
         met(low_rmse_ok)],
        ["the same at high velocity",
         f"{num(rmse('sine-high'), 3)} vs {num(rmse('sine-high', 'model'), 3)} N·m ({num(ratio, 2)}×)",
         met(ratio <= 0.5) + f" (the exact model of the warm, worn joint, known beforehand, gets "
         f"{num(rmse('sine-high', 'model', warm), 3)} N·m; see below)"],
        ["default plant: best variant's friction RMSE ≤ the model's at high velocity",
         f"{num(rmse('sine-high', report=plain), 3)} vs {num(rmse('sine-high', 'model', plain), 3)} N·m "
         f"({num(default_ratio, 2)}×; plain observer {num(rmse('sine-high', 'observer', plain), 3)}); "
         f"with the drive's velocity estimate at 320 Hz instead of 160 Hz, "
         f"{num(rmse('sine-high', report=pll320), 3)} vs "
         f"{num(rmse('sine-high', 'model', pll320), 3)} N·m",
         f"{met(default_ratio <= 1)} with the default drive; {met(fast_320)} with the faster velocity "
         "estimate (see \"What the drive's velocity estimate costs\")"],
        ["default plant: never worse than `none`",
         f"lowest improvement of `model+observer`: {worst['case']} {signed(worst['vel_improvement_pct'])}",
         met(worst["vel_improvement_pct"] >= 0)],
    ]
    return markdown(["target (`compare --realistic` unless named)", "reached", ""], rows)


# docs/results.md's frictionless.toml (its comment left out).
FRICTIONLESS = """\
[sim.plant.friction.motor]
coulomb_nm = 0.0
stiction_nm = 0.0
viscous_nm_s_per_rad = 0.0

[sim.plant.friction.link]
coulomb_nm = 0.0
stiction_nm = 0.0
viscous_nm_s_per_rad = 0.0
load_coefficient = 0.0

[friction_model]
coulomb_nm = 0.01
viscous_nm_s_per_rad = 0.01
"""


def floors(gw):
    """Per case, the least RMS velocity error of the gateway's loop at K_μ = 100 s⁻¹ on the
    frictionless joint (not `drive`, the drive's own loop, nor `observer+`, which raises K_μ)."""
    run = gw("compare", "--config", gw.config("frictionless.toml", FRICTIONLESS))["result"]
    modes = ("none", "model", "model+observer", "observer")
    floor = {}
    for r in run["rows"]:
        if r["mode"] in modes:
            floor[r["case"]] = min(r["rms_vel_error_rad_s"], floor.get(r["case"], float("inf")))
    return floor


def ceiling(real, floor, case):
    """The improvement over the realistic joint's `none` that reaching the floor would give, %."""
    none = row(real, case, "none")["rms_vel_error_rad_s"]
    return 100 * (none - floor[case]) / none


@table("docs/results.md", "floor")
def _(gw):
    floor, real = floors(gw), gw("compare", "--realistic")["result"]
    rows = []
    for case in floor:
        model = row(real, case, "model")["vel_improvement_pct"]
        both = row(real, case, "model+observer")["vel_improvement_pct"]
        rows.append([case, num(row(real, case, "none")["rms_vel_error_rad_s"], 5), num(floor[case], 5),
                     pct(ceiling(real, floor, case)), pct(model), pct(both),
                     pct(model + 20) + (" (met)" if both >= model + 20 else "")])
    return markdown(["case", "`none`, rad/s", "floor, rad/s", "ceiling", "model", "`model+observer`",
                     "target"], rows)


def pll(hz):
    """docs/results.md's pll320.toml, at `hz`."""
    return f"[sim.plant.sensors]\nvelocity_filter_bandwidth_hz = {hz:.1f}\n"


@table("docs/results.md", "pll")
def _(gw):
    runs = {}
    for hz in (160, 320, 640):
        extra = [] if hz == 160 else ["--config", gw.config(f"pll{hz}.toml", pll(hz))]
        runs[hz] = (gw("compare", *extra)["result"], gw("compare", "--realistic", *extra)["result"])

    def cells(plant, case, field, show):
        out = []
        for hz in (160, 320, 640):
            report = runs[hz][plant]
            model, both = (row(report, case, m)[field] for m in ("model", "model+observer"))
            out.append(show(model, both))
        return out

    def improvement(gain):
        return lambda m, b: f"{num(m, 1)} / {num(b, 1)} %" + (f" ({points(gap(b, m))})" if gain else "")

    def rmse(m, b):
        return f"{num(m, 3)} / {'**' + num(b, 3) + '**' if b < m else num(b, 3)} N·m"

    rows = [
        ["default plant, sine-high", *cells(0, "sine-high", "vel_improvement_pct", improvement(False))],
        ["default plant, sine-high friction RMSE", *cells(0, "sine-high", "compensation_rmse_nm", rmse)],
        ["realistic, sine-high", *cells(1, "sine-high", "vel_improvement_pct", improvement(True))],
        ["realistic, sine-high-payload",
         *cells(1, "sine-high-payload", "vel_improvement_pct", improvement(True))],
        ["realistic, sine-high friction RMSE", *cells(1, "sine-high", "compensation_rmse_nm", rmse)],
    ]
    return markdown(["velocity estimate (each cell: model / `model+observer`; bold: below the model)",
                     "160 Hz (default)", "320 Hz", "640 Hz"], rows)


def worst_corners(report, site, cases):
    """Per case and mode, the mismatched row that kept least (a stopped run least of all)."""
    worst = []
    for right in report["matched"]["rows"]:
        rows = [r for r in report["rows"] if r["mismatch"]["kt_error"] == site
                and r["case"] == right["case"] and r["mode"] == right["mode"]]
        if rows and right["case"] in cases:
            worst.append(min(rows, key=lambda r: -float("inf") if r["fault"] else r["kept_pct"]))
    return worst


def mismatch_table(report, site):
    rows = []
    for w in worst_corners(report, site, SINES):
        m = w["mismatch"]
        stopped = w["fault"] is not None
        rows.append([w["case"], f"`{w['mode']}`", num(w["matched_vel_improvement_pct"], 1),
                     "stopped" if stopped else num(w["vel_improvement_pct"], 1),
                     "stopped" if stopped else num(w["kept_pct"], 1),
                     num(w["none_rms_vel_error_ratio"], 2),
                     "-" if stopped else num(w["rms_vel_error_ratio"], 2),
                     f"inertia ×{m['inertia_factor']}, K_t ×{m['kt_factor']}"])
    return markdown(["case", "mode", "matched %", "mismatch %", "kept %", "none ×", "mode ×",
                     "worst corner"], rows)


SINES = ["sine-low", "sine-high", "sine-low-payload", "sine-high-payload"]


@table("docs/results.md", "mismatch-motor")
def _(gw):
    return mismatch_table(gw("compare", "--mismatch")["result"], "motor")


@table("docs/results.md", "mismatch-gateway")
def _(gw):
    return mismatch_table(gw("compare", "--mismatch")["result"], "gateway")


def corner(gw, inertia, kt):
    """A configuration with the controller's inertia and the gateway's K_t off by these factors,
    and the identified friction model as identified through that K_t."""
    model = gw("identify")["result"]["model"]
    text = f"""\
[model]
link_inertia_kg_m2 = {0.05 * inertia!r}
rotor_inertia_kg_m2 = {0.25 * inertia!r}
link_mass_kg = 1.0
link_com_m = 0.15
payload_kg = 0.0
payload_arm_m = 0.3
gravity_m_s2 = 0.0

[drive]
kt_nm_per_a = {0.1 * kt!r}

[friction_model]
coulomb_nm = {model['coulomb_nm'] * kt!r}
viscous_nm_s_per_rad = {model['viscous_nm_s_per_rad'] * kt!r}
"""
    return gw.config(f"corner-{inertia}-{kt}.toml", text)


@table("docs/results.md", "kt-gateway-corners")
def _(gw):
    corners = [(1.0, 1.0), (1.0, 1.1), (1.0, 0.9), (1.2, 1.0), (1.2, 1.1), (0.8, 1.1)]
    modes = ("none", "model", "observer", "model+observer")
    runs = gw.all(*(("sine", "--amplitude", "0.5", "--frequency", "1", "--payload", "2",
                     "--compensation", mode, "--config", corner(gw, inertia, kt))
                    for inertia, kt in corners for mode in modes))
    errors = [num(run["metrics"]["rms_vel_error_rad_s"], 5) for run in runs]
    rows = [[f"×{inertia}, ×{kt}", *errors[i * len(modes):(i + 1) * len(modes)]]
            for i, (inertia, kt) in enumerate(corners)]
    return markdown(["inertia, gateway K_t", *(f"`{m}`" for m in modes)], rows)


@table("docs/results.md", "kmu-ladder")
def _(gw):
    ladder = (500, 400, 350, 300, 250, 200)
    # 200 s⁻¹ is compare's own: its runs are those of the other tables.
    flags = [[] if k == 200 else ["--k-mu-reversal", str(k)] for k in ladder]
    runs = gw.all(*(c for f in flags for c in (("compare", *f), ("compare", "--mismatch", *f))))
    rows = []
    for k, matched, mismatch in zip(ladder, runs[::2], runs[1::2]):
        matched, mismatch = matched["result"], mismatch["result"]
        stopped = sum(1 for r in mismatch["rows"] if r["mode"] == "observer+" and r["fault"])

        def kept(site, cases):
            worst = [w for w in worst_corners(mismatch, site, cases) if w["mode"] == "observer+"]
            least = min(worst, key=lambda r: -float("inf") if r["fault"] else r["kept_pct"])
            return "stopped" if least["fault"] else pct(least["kept_pct"])

        rows.append([str(k), *(pct(row(matched, c, "observer+")["vel_improvement_pct"])
                               for c in ("sine-low", "sine-high", "sine-low-payload")),
                     str(stopped), kept("motor", SINES), kept("gateway", SINES[:2])])
    return markdown(["K_μ near reversals, s⁻¹", "sine-low", "sine-high", "sine-low-payload",
                     "`observer+` runs stopped", "kept, motor", "kept, gateway"], rows)


@table("docs/results.md", "impedance")
def _(gw):
    rows, learned = [], []
    for realistic in (False, True):
        plant = "`--realistic`" if realistic else "default"
        for comp in ("none", "model", "observer"):
            run = gw("impedance", "--stiffness", "20", "--damping", "2", "--compensation", comp,
                     *(["--realistic"] if realistic else []))
            m, friction = run["metrics"], run["parameters"]["learned_friction"]
            if friction:
                learned.append(f"{plant} F_c = {num(friction['model']['coulomb_nm'], 3)} N·m, F_v = "
                               f"{num(friction['model']['viscous_nm_s_per_rad'], 3)} N·m·s/rad "
                               f"({friction['samples']} samples)")
            k = m["stiffness_nm_per_rad"]
            rows.append([plant, "model (identified cold)" if realistic and comp == "model" else comp,
                         f"{num(k, 2)} ({signed(100 * (k - 20) / 20)})",
                         num(m["damping_nm_s_per_rad"], 2), f"{num(m['friction_nm'], 3)} N·m",
                         f"{num(m['breakaway_nm'], 3)} N·m", f"{num(m['rms_deviation_rad'], 3)} rad"])
    table = markdown(["plant", "compensation", "stiffness", "damping", "drag while moving",
                      "felt breakaway", "RMS deviation"], rows)
    return table + "\n\nFriction the observer learned: " + "; ".join(learned) + "."


# --- docs/collision.md ----------------------------------------------------------------------

@table("docs/collision.md", "collision-quiet")
def _(gw):
    friction = Path(gw.scratch) / "friction.toml"
    identified = gw("identify", "--output", str(friction))
    noise, threshold = identified["result"]["noise"], identified["collision_threshold_nm"]
    config = gw.config("collision.toml", friction.read_text() + '\n[collision]\nreaction = "report"\n')
    report = gw("compare", "--realistic", "--config", config)["result"]
    cases, worst = {}, (float("-inf"), None)
    for r in report["rows"]:
        e = r["external_torque"]
        peak, quiet = cases.get(r["case"], (float("-inf"), float("-inf")))
        cases[r["case"]] = (max(peak, e["peak_nm"] or float("-inf")),
                            max(quiet, e["quiet_threshold_nm"] or float("-inf")))
        if (e["quiet_threshold_nm"] or float("-inf")) > worst[0]:
            worst = (e["quiet_threshold_nm"], f"`{r['case']}`, `{r['mode']}`")
    plain = [c for c in cases if not c.endswith("-payload")]
    rows = [[c, num(cases[c][0], 2), num(cases[c][1], 2), "", c + "-payload",
             num(cases[c + "-payload"][0], 2), num(cases[c + "-payload"][1], 2)] for c in plain]
    collisions = sum(r["external_torque"]["collisions"] for r in report["rows"])
    table = markdown(["case", "largest \\|τ̂_ext\\|, N·m", "quiet from, N·m", "", "case",
                      "largest \\|τ̂_ext\\|, N·m", "quiet from, N·m"], rows)
    return (f"`identify`: RMS {num(noise['rms_nm'], 3)} N·m, largest excess "
            f"{num(noise['peak_nm'], 3)} N·m, so a threshold of {num(threshold, 3)} N·m.\n\n"
            + table + f"\n\n{len(report['rows'])} runs, {collisions} collisions. The whole suite "
            f"is quiet from {num(worst[0], 3)} N·m ({worst[1]}), "
            f"{num(worst[0] / noise['peak_nm'], 1)} × the identification's largest excess; the "
            f"threshold is {num(threshold / worst[0], 2)} × that.")


# --- docs/drive-loop.md ---------------------------------------------------------------------

DRIVE_MODES = ["drive", "drive+model", "drive+model+observer", "drive+observer", "drive+observer+"]

# docs/drive-loop.md's adapter.toml: a USB-CAN adapter's 1 ms each way, and the setpoints led
# by that round trip and half a 250 Hz period.
ADAPTER = """\
[sim.bus]
latency_s = 0.001

[control]
setpoint_lead_s = 0.004
"""


def slow_host(gw):
    return gw("compare", "--realistic", "--rate", "250", "--config",
              gw.config("adapter.toml", ADAPTER))["result"]


@table("docs/drive-loop.md", "drive-loop")
def _(gw):
    fast, slow = gw("compare", "--realistic")["result"], slow_host(gw)
    rows = []
    for case in ("sine-low", "sine-high"):
        for mode in ["none", "model", "model+observer", "observer", "observer+"] + DRIVE_MODES:
            f, s = row(fast, case, mode), row(slow, case, mode)
            kept = "-" if mode in ("none", "drive") or None in (
                s["vel_improvement_pct"], f["vel_improvement_pct"]) else pct(
                100 * s["vel_improvement_pct"] / f["vel_improvement_pct"])
            rows.append([f"`{case}`", f"`{mode}`", pct(f["vel_improvement_pct"]),
                         pct(f["pos_improvement_pct"]),
                         pct(s["vel_improvement_pct"]) + (" STOPPED" if s["fault"] else ""),
                         pct(s["pos_improvement_pct"]), kept])
    return markdown(["case", "mode", "velocity, 1 kHz", "position, 1 kHz",
                     "velocity, 250 Hz + 1 ms", "position, 250 Hz + 1 ms",
                     "velocity kept at 250 Hz"], rows)


@table("docs/drive-loop.md", "drive-loop-mit")
def _(gw):
    report = gw("--protocol", "mit", "compare", "--realistic")["result"]
    rows = []
    for case in ("sine-low", "sine-high"):
        for mode in ["none", "model", "model+observer", "observer", "observer+"] + DRIVE_MODES:
            r = row(report, case, mode)
            stopped = " STOPPED" if r["fault"] else ""
            rows.append([f"`{case}`", f"`{mode}`", pct(r["vel_improvement_pct"]) + stopped,
                         pct(r["pos_improvement_pct"])])
    return markdown(["case", "mode", "velocity, 1 kHz", "position, 1 kHz"], rows)


@table("docs/drive-loop.md", "drive-impedance")
def _(gw):
    rows = []
    for protocol, k in (("odrive", "20"), ("mit", "20"), ("mit", "100"), ("mit", "500")):
        for owner in ("gateway", "drive"):
            run = gw("--protocol", protocol, "impedance", "--stiffness", k, "--damping", "2",
                     "--compensation", "model", "--position-loop", owner)
            m = run["metrics"]
            stiffness = m["stiffness_nm_per_rad"]
            rows.append([protocol, k, owner,
                         f"{num(stiffness, 1)} ({signed(100 * (stiffness / float(k) - 1))})",
                         f"{num(m['damping_nm_s_per_rad'], 2)} "
                         f"({signed(100 * (m['damping_nm_s_per_rad'] / 2 - 1))})",
                         f"{num(m['friction_nm'], 3)} N·m", f"{num(m['breakaway_nm'], 3)} N·m",
                         f"{num(m['rms_deviation_rad'], 4)} rad"])
    return markdown(["drive", "K, N·m/rad", "loop", "stiffness", "damping (D = 2)", "drag while moving",
                     "felt breakaway", "RMS deviation"], rows)


# The push of the stiffness sweep: firm enough to move a stiff spring, within the MIT joint's
# torque limit.
STIFF_PUSH = ("--disturbance", "ramp:1:3:6", "--disturbance", "sine:6:1:4")


@table("docs/drive-loop.md", "host-stiffness")
def _(gw):
    rows = []
    runs = [("gateway", k) for k in (250, 500, 1000, 2000, 4000)] + [("drive", 500)]
    for owner, k in runs:
        run = gw("--protocol", "mit", "impedance", "--stiffness", str(k), "--damping", "2",
                 "--compensation", "model", "--position-loop", owner, *STIFF_PUSH)
        m, fault = run["metrics"], run["fault"]
        stiffness, damping = m["stiffness_nm_per_rad"], m["damping_nm_s_per_rad"]
        holds = abs(stiffness / k - 1) < 0.1
        verdict = ("stopped: the supervisor saw the torque oscillate at the limit" if fault
                   else "holds" if holds and damping > 0
                   else "holds, rings: the loop's damping is negative, the joint's friction "
                        "stops it" if holds
                   else "does not hold: it oscillates")
        rows.append([owner, str(k), f"{num(stiffness, 0)} ({signed(100 * (stiffness / k - 1))})",
                     num(damping, 2), verdict])
    return markdown(["loop", "K, N·m/rad", "stiffness", "damping (D = 2)", "verdict"], rows)


@table("docs/drive-loop.md", "damping-causes")
def _(gw):
    plants = [
        ("the sim's joint", "model", None),
        ("stiction at the Coulomb level", "model",
         "[sim.plant.friction.motor]\nstiction_nm = 1.0\n[sim.plant.friction.link]\nstiction_nm = 1.5\n"),
        ("no friction", "none",
         "[sim.plant.friction.motor]\ncoulomb_nm = 0.0\nstiction_nm = 0.0\nviscous_nm_s_per_rad = 0.0\n"
         "[sim.plant.friction.link]\ncoulomb_nm = 0.0\nstiction_nm = 0.0\nviscous_nm_s_per_rad = 0.0\n"
         "load_coefficient = 0.0\n"),
    ]
    rows = []
    for i, (plant, compensation, text) in enumerate(plants):
        config = ("--config", gw.config(f"damping-{i}.toml", text)) if text else ()
        cells = []
        for owner in ("gateway", "drive"):
            m = gw(*config, "--protocol", "mit", "impedance", "--stiffness", "500", "--damping", "2",
                   "--compensation", compensation, "--position-loop", owner, *STIFF_PUSH)["metrics"]
            d = m["damping_nm_s_per_rad"]
            cells.append(f"{num(d, 2)} ({signed(100 * (d / 2 - 1))})")
        rows.append([plant, f"`{compensation}`", *cells])
    return markdown(["plant", "compensation", "damping, gateway loop", "damping, drive loop"], rows)


@table("docs/results.md", "planar2")
def _(gw):
    report = gw("compare", "--model", "planar2")["result"]
    joints = range(1, len(report["motion"]["amplitude_rad"]) + 1)
    header = ["K_μ, s⁻¹", *(f"{what}, joint {i}" for i in joints for what in ("RMSE, N·m", "normalised")),
              *(f"RMS position error, rad, joint {i}" for i in joints)]
    rows = []
    for rung in report["ladder"]:
        friction = [(num(f["rmse_nm"], 4), num(f["normalised"], 3)) if f else ("-", "-")
                    for f in rung["friction"]]
        rows.append([num(rung["k_mu_per_s"], 0), *(x for pair in friction for x in pair),
                     *(num(e, 6) for e in rung["rms_pos_error_rad"])])
    return markdown(header, rows)


# --- docs/arm.md --------------------------------------------------------------------------


def arm_tables(report):
    motion, joints = report["motion"], report["joints"]
    out = (f"Joint-space sine, A = {motion['amplitude_rad']} rad at f = {motion['frequency_hz']} Hz, "
           f"{motion['duration_s']} s per run (the first second not scored), "
           f"K_μ {num(report['k_mu_per_s'], 0)} s⁻¹:\n\n")
    out += markdown(["joint", "node", "RMS vel none, rad/s", "RMS vel observer, rad/s", "improvement"],
                    [[j["name"], str(j["node"]), num(j["rms_vel_none_rad_s"], 5),
                      num(j["rms_vel_observer_rad_s"], 5), pct(j["improvement_pct"])] for j in joints])
    if all(j["coupled"] for j in joints):
        out += "\n\nFriction estimate against the plant's, RMSE on the observer run's samples:\n\n"
        out += markdown(["joint", "coupled, N·m", "per-joint, N·m", "ratio"],
                        [[j["name"], num(j["coupled"]["rmse_nm"], 4), num(j["per_joint"]["rmse_nm"], 4),
                          f"{num(j['per_joint']['rmse_nm'] / j['coupled']['rmse_nm'], 2)}×"] for j in joints])
    return out


@table("docs/arm.md", "arm3")
def _(gw):
    return arm_tables(gw("compare", "--arm", "gateway/arms/arm3.toml")["result"])


@table("docs/arm.md", "arm3-one-bus")
def _(gw):
    shipped = (ROOT / "gateway/arms/arm3.toml").read_text()
    one_bus = re.sub(r'(?m)^bus = .*\n', "", shipped).replace(
        'urdf = "arm3.urdf"', f'urdf = "{ROOT / "gateway/arms/arm3.urdf"}"')
    arm = gw.config("arm3-one-bus.toml", one_bus)
    return arm_tables(gw("compare", "--arm", arm, "--rate", "600")["result"])


@table("docs/arm.md", "planar2")
def _(gw):
    return arm_tables(gw("compare", "--arm", "gateway/arms/planar2.toml", "--arm-amplitude", "0.5,0.4",
                         "--arm-frequency", "0.5,0.8")["result"])


@table("docs/arm.md", "planar2-mixed")
def _(gw):
    return arm_tables(gw("compare", "--arm", "gateway/arms/planar2-mixed.toml")["result"])


@table("docs/arm.md", "mit-elbow")
def _(gw):
    mixed = (ROOT / "gateway/arms/planar2-mixed.toml").read_text()
    wide = gw.config("planar2-mixed-ak80-6.toml", re.sub(r"(?m)^mit_preset = .*\n", "", mixed))
    runs = [("ODrive (`planar2.toml`)", "gateway/arms/planar2.toml"),
            ("MIT, AK70-10: ±50 rad/s in 24 mrad/s steps (`planar2-mixed.toml`)",
             "gateway/arms/planar2-mixed.toml"),
            ("MIT, AK80-6 V2: ±76 rad/s in 37 mrad/s steps (its `mit_preset` line deleted)", wide)]
    rows = []
    for drive, arm in runs:
        elbow = next(j for j in gw("compare", "--arm", arm)["result"]["joints"] if j["name"] == "elbow")
        rows.append([drive, pct(elbow["improvement_pct"])])
    return markdown(["elbow drive", "elbow's improvement"], rows)


# --- main ---------------------------------------------------------------------------------


def marker(name, end):
    return f"<!-- table:{name} {'end' if end else 'begin'} -->"


def replace(text, name, body, doc):
    begin, end = marker(name, False), marker(name, True)
    if text.count(begin) != 1 or text.count(end) != 1:
        sys.exit(f"{doc}: needs exactly one {begin} and one {end}")
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    return f"{head}{begin}\n\n{body}\n\n{end}{tail}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true", help="rewrite the tables in the docs")
    mode.add_argument("--check", action="store_true", help="exit 1 where a table differs")
    parser.add_argument("--jobs", type=int, default=os.cpu_count(), help="commands at once")
    args = parser.parse_args()
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    binary = os.environ.get("GATEWAY", str(target / "release" / "gateway"))
    start = time.monotonic()
    with tempfile.TemporaryDirectory() as scratch, ThreadPoolExecutor(len(TABLES)) as tables:
        gw = Gateway(binary, scratch, args.jobs)
        bodies = list(tables.map(lambda t: t[2](gw).strip(), TABLES))
        gw.pool.shutdown()
    docs = {doc: (ROOT / doc).read_text() for doc, _, _ in TABLES}
    new = dict(docs)
    for (doc, name, _), body in zip(TABLES, bodies):
        before = new[doc]
        new[doc] = replace(before, name, body, doc)
        if args.check and new[doc] != before:
            print(f"{doc}: table {name} differs from what the code produces:")
            old_body = before.split(marker(name, False))[1].split(marker(name, True))[0]
            new_body = new[doc].split(marker(name, False))[1].split(marker(name, True))[0]
            sys.stdout.writelines(difflib.unified_diff(
                old_body.splitlines(True), new_body.splitlines(True),
                f"{doc} (committed)", f"{doc} (generated)"))
    for doc in docs:
        unknown = set(re.findall(r"<!-- table:(\S+) begin -->", new[doc])) - {
            name for d, name, _ in TABLES if d == doc}
        if unknown:
            sys.exit(f"{doc}: no generator for the table(s) {', '.join(sorted(unknown))}")
    changed = [doc for doc in docs if new[doc] != docs[doc]]
    took = f"{len(TABLES)} tables, {len(gw.runs)} commands, {time.monotonic() - start:.0f} s"
    if args.write:
        for doc in changed:
            (ROOT / doc).write_text(new[doc])
        print(f"rewrote {', '.join(changed) or 'nothing'} ({took})")
    elif changed:
        sys.exit(f"regenerate with scripts/docs/tables.py --write ({took})")
    else:
        print(f"every generated table is up to date ({took})")


if __name__ == "__main__":
    main()
