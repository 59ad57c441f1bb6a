"""Type stubs of canjoint (the extension module canjoint._canjoint and its package)."""

import os
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__all__ = [
    "BusError",
    "CanjointError",
    "ConfigError",
    "FaultError",
    "Gateway",
    "Motion",
    "RefusedError",
    "State",
    "Subscription",
]

class CanjointError(Exception):
    """Every error of canjoint."""

    name: str
    """What went wrong, by name (the gateway's variant name, e.g. ``NodeSilent``)."""
    reason: str
    """The gateway's message."""

class FaultError(CanjointError):
    """The run stopped on a fault (the joints are safely stopped), or a drive did not answer."""

class BusError(CanjointError):
    """The bus failed."""

class ConfigError(CanjointError):
    """A setting or argument is invalid; nothing was sent to a drive for it."""

class RefusedError(CanjointError):
    """The supervisor refused a command; nothing moved for it."""

Metrics = Dict[str, Any]
"""A motion's metrics: the keys of the CLI's ``--json`` ``metrics``."""

class State:
    """The server's state after one control cycle; per-joint values are numpy arrays."""

    @property
    def seq(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def phase(self) -> str: ...
    @property
    def fault(self) -> Optional[str]: ...
    @property
    def missed(self) -> int: ...
    @property
    def nodes(self) -> npt.NDArray[np.uint8]: ...
    @property
    def fresh(self) -> npt.NDArray[np.bool_]: ...
    @property
    def q_rad(self) -> npt.NDArray[np.float64]: ...
    @property
    def qd_rad_s(self) -> npt.NDArray[np.float64]: ...
    @property
    def tau_m_nm(self) -> npt.NDArray[np.float64]: ...
    @property
    def torque_out_nm(self) -> npt.NDArray[np.float64]: ...
    @property
    def friction_est_nm(self) -> npt.NDArray[np.float64]: ...
    @property
    def friction_comp_nm(self) -> npt.NDArray[np.float64]: ...
    @property
    def friction_true_nm(self) -> npt.NDArray[np.float64]: ...
    @property
    def q_ref_rad(self) -> npt.NDArray[np.float64]: ...
    @property
    def qd_ref_rad_s(self) -> npt.NDArray[np.float64]: ...
    @property
    def k_mu_per_s(self) -> npt.NDArray[np.float64]: ...
    @property
    def motion_id(self) -> npt.NDArray[np.uint64]: ...
    @property
    def motion_elapsed_s(self) -> npt.NDArray[np.float64]: ...
    @property
    def compensation(self) -> List[str]: ...
    @property
    def joints(self) -> List[Dict[str, Any]]: ...

class Motion:
    """A motion the gateway started."""

    @property
    def id(self) -> int: ...
    @property
    def command(self) -> str: ...
    @property
    def joints(self) -> Optional[List[Dict[str, Any]]]:
        """Every joint's metrics once ``wait()`` returned: ``[{"node": n, "metrics": {...}}]``."""
    def done(self) -> bool: ...
    def wait(self, timeout: Optional[float] = None) -> Optional[Metrics]:
        """Waits for the motion's end; returns its first joint's metrics.

        Raises ``TimeoutError`` after ``timeout`` s (wall clock), the fault if the server
        stopped on one during the motion, and ``KeyboardInterrupt`` on Ctrl-C after the
        safe stop.
        """

class Subscription:
    """A bounded subscription to the states; iterate over it."""

    @property
    def received(self) -> int: ...
    @property
    def dropped(self) -> int: ...
    @property
    def every(self) -> int: ...
    def close(self) -> None: ...
    def __iter__(self) -> Iterator[State]: ...
    def __next__(self) -> State: ...
    def __enter__(self) -> "Subscription": ...
    def __exit__(self, *exc: Any) -> None: ...

_Path = Union[str, "os.PathLike[str]"]

class Gateway:
    """A run of the joint server on a bus: open, command, wait, read, close (the safe stop)."""

    def __init__(
        self,
        bus: str = "sim",
        protocol: str = "odrive",
        nodes: Optional[Sequence[int]] = None,
        config: Union[_Path, Mapping[str, Any], None] = None,
        arm: Optional[_Path] = None,
        *,
        compensation: str = "observer",
        k_mu: Optional[float] = None,
        rate_hz: Optional[float] = None,
        faults: Optional[Sequence[str]] = None,
        seed: Optional[int] = None,
        payload_kg: Optional[float] = None,
        real_time: bool = False,
        candump: Optional[_Path] = None,
    ) -> None: ...
    @property
    def bus(self) -> str: ...
    @property
    def protocol(self) -> str: ...
    @property
    def nodes(self) -> List[int]: ...
    @property
    def rate_hz(self) -> float: ...
    @property
    def running(self) -> bool: ...
    @property
    def state(self) -> Optional[State]: ...
    @property
    def outcome(self) -> Optional[Dict[str, Any]]: ...
    def hold(self, joint: Optional[int] = None) -> Motion: ...
    def torque(self, torque_nm: float, joint: Optional[int] = None) -> Motion: ...
    def velocity(self, vel_rad_s: float, joint: Optional[int] = None) -> Motion: ...
    def position(self, q_rad: float, joint: Optional[int] = None) -> Motion: ...
    def step(
        self,
        vel_rad_s: float,
        duration_s: float = 3.0,
        ramp_s: float = 0.0,
        joint: Optional[int] = None,
    ) -> Motion: ...
    def ramp(self, to_rad: float, duration_s: float, joint: Optional[int] = None) -> Motion: ...
    def sine(
        self,
        amplitude_rad: float,
        frequency_hz: float,
        duration_s: float = 6.0,
        joint: Optional[int] = None,
    ) -> Motion: ...
    def points(
        self,
        t_s: npt.ArrayLike,
        q_rad: npt.ArrayLike,
        qd_rad_s: Optional[npt.ArrayLike] = None,
        joint: Optional[int] = None,
    ) -> Motion: ...
    def impedance(
        self,
        stiffness_nm_per_rad: float,
        damping_nm_s_per_rad: float,
        duration_s: float,
        joint: Optional[int] = None,
    ) -> Motion: ...
    def compensation(
        self,
        mode: Optional[str] = None,
        k_mu: Optional[float] = None,
        joint: Optional[int] = None,
    ) -> None: ...
    def stop(self, joint: Optional[int] = None) -> None: ...
    def subscribe(
        self,
        rate_hz: Optional[float] = None,
        queue: int = 1024,
        callback: Optional[Callable[[State], Any]] = None,
    ) -> Subscription: ...
    def close(self) -> Optional[Dict[str, Any]]: ...
    def __enter__(self) -> "Gateway": ...
    def __exit__(self, *exc: Any) -> bool: ...
