"""Python runs the same deterministic virtual-time experiments as the CLI, with the same metrics."""

import json
import subprocess

import canjoint


def cli_json(gateway_bin, *args):
    out = subprocess.run(
        [str(gateway_bin), *args, "--json", "--quiet", "--rt", "off"],
        check=True,
        capture_output=True,
        text=True,
        timeout=300,
    )
    return json.loads(out.stdout)


def test_a_step_gives_the_metrics_of_gateway_step_json(gateway_bin):
    cli = cli_json(gateway_bin, "step", "--velocity", "0.2", "--duration", "1.5")
    with canjoint.Gateway(bus="sim") as gw:
        motion = gw.step(0.2, duration_s=1.5)
        metrics = motion.wait(timeout=120)
        joints = motion.joints
    assert metrics == cli["metrics"]
    assert joints == cli["joints"]
    # Not vacuous: the step was scored, against the sim's truth.
    assert metrics["rise_time_s"] > 0 and metrics["observer_friction"]["samples"] > 1000


def test_a_sine_gives_the_metrics_of_gateway_sine_json_with_other_settings(gateway_bin):
    cli = cli_json(
        gateway_bin, "sine", "--amplitude", "0.2", "--frequency", "1", "--duration", "2",
        "--compensation", "none", "--k-mu", "50", "--seed", "7",
    )
    with canjoint.Gateway(bus="sim", compensation="none", k_mu=50, seed=7) as gw:
        metrics = gw.sine(0.2, 1.0, duration_s=2.0).wait(timeout=120)
    assert metrics == cli["metrics"]
    assert metrics["rms_pos_error_rad"] > 0


def test_a_different_step_gives_different_metrics(gateway_bin):
    cli = cli_json(gateway_bin, "step", "--velocity", "0.2", "--duration", "1.5")
    with canjoint.Gateway(bus="sim", compensation="none") as gw:
        metrics = gw.step(0.2, duration_s=1.5).wait(timeout=120)
    assert metrics["rise_time_s"] != cli["metrics"]["rise_time_s"]
