"""The server's commands from Python: streamed points, impedance, live compensation, stop."""

import numpy as np
import pytest

import canjoint


def states_until(gw, t_end_s):
    """The states of a fresh subscription up to bus time `t_end_s`."""
    states = []
    for state in gw.subscribe(queue=100_000):
        states.append(state)
        if state.t_s >= t_end_s:
            return states
    raise AssertionError("the server ended first")


def test_streamed_points_are_followed_and_extended():
    with canjoint.Gateway() as gw:
        gw.hold()
        t0 = next(iter(gw.subscribe())).t_s
        t = t0 + 0.2 + np.linspace(0.0, 1.0, 11)
        q = 0.05 * np.sin(np.linspace(0.0, np.pi / 2, 11))
        motion = gw.points(t, q)
        last = states_until(gw, t[-1] + 0.3)[-1]
        assert last.motion_id[0] == motion.id
        assert abs(last.q_rad[0] - q[-1]) < 5e-3
        # More points extend the stream: the same motion.
        more = gw.points(t[-1] + np.array([0.5, 1.0]), np.array([0.06, 0.07]))
        assert more.id == motion.id
        last = states_until(gw, t[-1] + 1.3)[-1]
        assert abs(last.q_rad[0] - 0.07) < 5e-3


def test_compensation_and_k_mu_change_live():
    with canjoint.Gateway() as gw:
        gw.velocity(0.2)
        gw.compensation(mode="none", k_mu=50.0)
        state = next(iter(gw.subscribe()))
        assert state.compensation == ["none"]
        assert state.k_mu_per_s[0] == 50.0
    # Before the first motion it sets the joints' start.
    with canjoint.Gateway() as gw:
        gw.compensation(k_mu=30.0)
        gw.velocity(0.1)
        assert next(iter(gw.subscribe())).k_mu_per_s[0] == 30.0


def test_impedance_with_the_raw_observer_is_refused():
    with canjoint.Gateway() as gw:
        gw.hold()
        with pytest.raises(canjoint.RefusedError) as raised:
            gw.impedance(20.0, 1.0, duration_s=0.5)
        assert "observer" in raised.value.reason


def test_impedance_holds_and_ends_at_its_duration():
    with canjoint.Gateway(compensation="none") as gw:
        gw.hold()
        motion = gw.impedance(20.0, 1.0, duration_s=0.5)
        motion.wait(timeout=60)
        assert motion.done()
        state = next(iter(gw.subscribe()))
        assert state.motion_id[0] != motion.id
        assert abs(state.q_rad[0]) < 0.01


def test_stop_ends_a_motion_and_its_wait_returns_its_metrics():
    with canjoint.Gateway() as gw:
        motion = gw.velocity(0.2)
        states_until(gw, 1.0)
        gw.stop()
        metrics = motion.wait(timeout=30)
        assert metrics["samples"] > 500
        assert metrics["rms_vel_error_rad_s"] < 0.05
        assert next(iter(gw.subscribe())).motion_id[0] == 0
