"""Faults, refusals and bad arguments raise the exception of their kind, naming what went wrong,
and a refused command moves nothing."""

import math

import numpy as np
import pytest

import canjoint


def test_the_exceptions_are_one_hierarchy():
    for kind in (canjoint.FaultError, canjoint.BusError, canjoint.ConfigError, canjoint.RefusedError):
        assert issubclass(kind, canjoint.CanjointError)
    assert issubclass(canjoint.CanjointError, Exception)
    assert not issubclass(canjoint.RefusedError, canjoint.FaultError)


@pytest.mark.parametrize(
    "fault, name",
    [("silent-after=0.5s", "NodeSilent"), ("corrupt-feedback=0.05", "Implausible")],
)
def test_a_sim_fault_raises_the_fault_exception_with_its_name(fault, name):
    gw = canjoint.Gateway(faults=[fault])
    motion = gw.step(0.1, duration_s=2.0)
    with pytest.raises(canjoint.FaultError) as raised:
        motion.wait(timeout=120)
    assert raised.value.name == name
    assert "node 0" in raised.value.reason
    assert gw.outcome["fault_name"] == name
    assert not gw.running
    # The fault was raised once; the gateway then says it is closed.
    with pytest.raises(canjoint.CanjointError) as closed:
        gw.hold()
    assert closed.value.name == "Closed"
    gw.close()


def test_a_fault_not_yet_raised_is_raised_at_the_end_of_the_with_block():
    with pytest.raises(canjoint.FaultError) as raised:
        with canjoint.Gateway(faults=["silent-after=0.2s"]) as gw:
            gw.hold()
            for state in gw.subscribe(rate_hz=100):
                pass  # ends when the server stops
    assert raised.value.name == "NodeSilent"


def test_a_refused_first_motion_moves_nothing():
    gw = canjoint.Gateway()
    with pytest.raises(canjoint.RefusedError) as raised:
        gw.step(1e4)
    assert raised.value.name == "VelocityOverLimit"
    with pytest.raises(canjoint.RefusedError):
        gw.step(math.nan)
    with pytest.raises(canjoint.RefusedError):
        gw.torque(0.1, joint=7)
    # Nothing was started: no state, no outcome, the server never ran.
    assert gw.state is None
    assert gw.close() is None


def test_a_refused_command_leaves_the_running_motion_as_it_was():
    with canjoint.Gateway() as gw:
        hold = gw.hold()
        before = next(iter(gw.subscribe()))
        with pytest.raises(canjoint.RefusedError) as raised:
            gw.torque(1000.0)
        assert raised.value.name == "torque"
        assert "torque limit" in raised.value.reason
        with pytest.raises(canjoint.RefusedError):
            gw.position(3.0)
        with pytest.raises(canjoint.RefusedError):
            gw.points(np.array([1.0, 2.0]), np.array([0.0, math.nan]))
        after = next(iter(gw.subscribe()))  # a state from after the refusals
        assert after.seq > before.seq
        assert list(after.motion_id) == [hold.id]
        assert abs(after.q_rad[0] - before.q_rad[0]) < 1e-3
        assert abs(after.torque_out_nm[0]) < 1.0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(protocol="canopen"), "protocol"),
        (dict(config={"control": {"rate_hz": -1}}), "Invalid"),
        (dict(config={"nonsense": 1}), "Parse"),
        (dict(config="/nonexistent/canjoint.toml"), "Io"),
        (dict(nodes=[0, 0]), "NodeTwice"),
        (dict(compensation="model"), "compensation"),
        (dict(compensation="psychic"), "compensation"),
        (dict(faults=["explode=1"]), "faults"),
        (dict(k_mu=-5), "Invalid"),
        (dict(bus="socketcand://"), "BadSpec"),
    ],
)
def test_a_bad_argument_raises_the_configuration_exception(kwargs, name):
    with pytest.raises(canjoint.ConfigError) as raised:
        canjoint.Gateway(**kwargs)
    assert raised.value.name == name
    assert raised.value.reason


def test_bad_arguments_of_the_api_itself_are_refused():
    with canjoint.Gateway() as gw:
        with pytest.raises(canjoint.ConfigError):
            gw.subscribe(rate_hz=5000)
        with pytest.raises(canjoint.ConfigError):
            gw.subscribe(queue=0)
        with pytest.raises(canjoint.ConfigError):
            gw.points(np.zeros(3), np.zeros(2))
        with pytest.raises(canjoint.ConfigError):
            gw.compensation(mode="magic")
        motion = gw.hold()
        with pytest.raises(canjoint.ConfigError):
            motion.wait(timeout=-1)
        with pytest.raises(TimeoutError):
            motion.wait(timeout=0.05)
