"""Ctrl-C in the middle of a sine: the safe stop (in the run's candump record), then
KeyboardInterrupt in the script."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

from conftest import safe_stop_recorded

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import canjoint

    gw = canjoint.Gateway(real_time=True, candump=sys.argv[1])
    motion = gw.sine(0.1, 0.5, duration_s=60.0)
    next(iter(gw.subscribe()))
    print("running", flush=True)
    try:
        motion.wait()
        print("ended without the signal", flush=True)
    except KeyboardInterrupt:
        print(json.dumps({"interrupted": True, "outcome": gw.outcome, "running": gw.running}), flush=True)
    """
)


def test_sigint_during_a_sine_stops_safely_then_raises_keyboard_interrupt(tmp_path):
    record = tmp_path / "sine.log"
    child = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(record)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "running"
        time.sleep(0.5)
        started = time.monotonic()
        child.send_signal(signal.SIGINT)
        out, _ = child.communicate(timeout=30)
        took_s = time.monotonic() - started
    finally:
        if child.poll() is None:
            child.kill()
    report = json.loads(out.strip().splitlines()[-1])
    assert report["interrupted"]
    assert not report["running"]
    assert report["outcome"]["fault_name"] == "Interrupted"
    assert "SIGINT" in report["outcome"]["fault"]
    assert report["outcome"]["stop_error"] is None
    assert report["outcome"]["elapsed_s"] < 30
    assert took_s < 10
    assert child.returncode == 0
    assert safe_stop_recorded(record)
