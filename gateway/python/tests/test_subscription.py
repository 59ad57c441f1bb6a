"""A bounded subscription receives every snapshot, or says exactly how many it lost."""

import threading
import time

import numpy as np

import canjoint

RATE_HZ = 1000.0
SPAN_S = 10.0


def motion_states(sub, motion_id, slow=False):
    """The states of one motion from an iterator, until the motion has ended."""
    states = []
    for state in sub:
        if state.motion_id[0] == motion_id:
            states.append(state)
            if slow and len(states) % 50 == 0:
                time.sleep(0.01)  # a consumer that falls behind now and then
        elif states:
            break
    return states


def check_accounting(states):
    """Each state's `missed` is exactly the cycles between it and the one before it."""
    lost = 0
    for before, state in zip(states, states[1:]):
        assert state.seq - before.seq - 1 == state.missed, (before.seq, state.seq, state.missed)
        lost += state.missed
    return lost


def test_a_1_khz_subscription_over_10_s_of_virtual_time_accounts_for_every_snapshot():
    with canjoint.Gateway() as gw:
        everything = []
        complete = gw.subscribe(rate_hz=RATE_HZ, queue=20_000, callback=everything.append)
        lossy = gw.subscribe(rate_hz=RATE_HZ, queue=8)
        assert complete.every == 1 and lossy.every == 1
        motion = gw.sine(0.1, 0.5, duration_s=SPAN_S)
        slow = motion_states(lossy, motion.id, slow=True)
        motion.wait(timeout=120)
        complete.close()

    # The big queue got every cycle of the motion, consecutive: 10 s at 1 kHz (the cycles
    # follow the drive's samples, so one more or less than 10 000).
    own = [s for s in everything if s.motion_id[0] == motion.id]
    assert check_accounting(own) == 0
    assert len(own) == own[-1].seq - own[0].seq + 1
    assert abs(len(own) - SPAN_S * RATE_HZ) <= 2
    assert complete.dropped == 0
    # The small queue lost some (its consumer sleeps), and counted each one it lost.
    lost = check_accounting(slow)
    assert lost > 0
    assert len(slow) + lost == slow[-1].seq - slow[0].seq + 1
    assert lossy.dropped >= lost


def test_a_decimated_subscription_gets_every_nth_cycle():
    with canjoint.Gateway() as gw:
        sub = gw.subscribe(rate_hz=100, queue=10_000)
        motion = gw.step(0.1, duration_s=2.0)
        states = motion_states(sub, motion.id)
    assert sub.every == 10
    seqs = np.array([s.seq for s in states])
    assert np.all(np.diff(seqs) == 10)
    assert len(states) in (199, 200)


def test_the_iteration_ends_with_the_server():
    gw = canjoint.Gateway()
    sub = gw.subscribe(rate_hz=10)
    gw.step(0.1, duration_s=1.0)
    threading.Timer(0.2, gw.close).start()
    phases = [s.phase for s in sub]
    assert phases[-1] == "stopped"
    assert "running" in phases


def test_state_has_typed_attributes():
    with canjoint.Gateway() as gw:
        assert gw.state is None
        gw.velocity(0.3)
        state = next(iter(gw.subscribe()))
        for name in ("q_rad", "qd_rad_s", "tau_m_nm", "friction_est_nm", "friction_true_nm", "q_ref_rad"):
            value = getattr(state, name)
            assert isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (1,)
        assert list(state.nodes) == [0]
        assert state.phase == "running"
        assert state.compensation == ["observer"]
        assert state.joints[0]["node"] == 0
        assert np.isfinite(state.friction_true_nm[0])
