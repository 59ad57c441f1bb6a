"""Every way out ends in the safe stop, as the run's candump record shows."""

import pytest

import canjoint
from conftest import safe_stop_recorded


def test_an_exception_in_the_with_block_stops_the_joints(tmp_path):
    record = tmp_path / "run.log"
    with pytest.raises(ZeroDivisionError):
        with canjoint.Gateway(candump=record) as gw:
            gw.velocity(0.2)
            next(iter(gw.subscribe()))
            1 / 0
    assert not gw.running
    assert gw.outcome["fault"] is None and gw.outcome["stop_error"] is None
    assert safe_stop_recorded(record)


def test_close_stops_the_joints_and_twice_is_harmless(tmp_path):
    record = tmp_path / "run.log"
    gw = canjoint.Gateway(candump=record)
    gw.sine(0.1, 1.0, duration_s=30.0)
    next(iter(gw.subscribe()))
    outcome = gw.close()
    assert outcome["fault"] is None and outcome["elapsed_s"] > 0
    assert gw.close() == outcome
    assert safe_stop_recorded(record)
    with pytest.raises(canjoint.CanjointError):
        gw.hold()


def test_a_run_that_never_moved_sends_no_motion(tmp_path):
    record = tmp_path / "run.log"
    gw = canjoint.Gateway(candump=record)
    assert gw.close() is None
    # The server never started: no frame of a run was written.
    assert not record.exists() or record.read_text() == ""


def test_a_gateway_left_open_is_stopped_at_the_interpreters_exit(tmp_path):
    import subprocess
    import sys

    record = tmp_path / "run.log"
    script = (
        "import sys, canjoint\n"
        "gw = canjoint.Gateway(candump=sys.argv[1])\n"
        "gw.velocity(0.2)\n"
        "next(iter(gw.subscribe()))\n"
    )
    subprocess.run([sys.executable, "-c", script, str(record)], check=True, timeout=60)
    assert safe_stop_recorded(record)
