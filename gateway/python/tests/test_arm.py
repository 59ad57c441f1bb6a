"""An arm opens from its file and runs, its joints' states as numpy arrays."""

import numpy as np

import canjoint
from conftest import ARMS


def test_the_planar_arm_runs_a_sine_on_both_joints():
    with canjoint.Gateway(arm=ARMS / "planar2.toml") as gw:
        assert gw.nodes == [1, 2]
        motion = gw.sine(0.05, 0.5, duration_s=2.0)
        metrics = motion.wait(timeout=120)
        state = gw.state
    assert [j["node"] for j in motion.joints] == [1, 2]
    assert metrics == motion.joints[0]["metrics"]
    for joint in motion.joints:
        assert joint["metrics"]["rms_pos_error_rad"] < 0.05
    assert state.q_rad.shape == (2,)
    # The arm hangs down: the shoulder near -π/2, as its file starts it.
    assert abs(state.q_rad[0] + np.pi / 2) < 0.2
    assert gw.outcome["fault"] is None


def test_one_joint_of_the_arm_moves_alone():
    with canjoint.Gateway(arm=ARMS / "planar2.toml") as gw:
        gw.hold()
        motion = gw.ramp(-1.4, 1.0, joint=1)
        motion.wait(timeout=120)
        state = gw.state
    assert abs(state.q_rad[0] - (-1.4)) < 0.02
    assert list(state.nodes) == [1, 2]
