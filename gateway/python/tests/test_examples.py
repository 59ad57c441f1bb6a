"""The examples in examples/python run and print what they promise."""

import subprocess
import sys

import pytest

from conftest import REPO


@pytest.mark.parametrize(
    "script, expected",
    [
        ("step.py", "rise time 10-90 %: 11.1 ms"),
        ("arm.py", "node 2: RMS position error"),
        ("sine_plot.py", "friction estimate RMSE"),
    ],
)
def test_an_example_runs(script, expected, tmp_path):
    out = subprocess.run(
        [sys.executable, str(REPO / "examples" / "python" / script)],
        cwd=tmp_path,
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert expected in out.stdout
