"""canjoint for Python: the CAN joint server embedded in your script.

Open a run with :class:`Gateway` (the embedded simulated joint by default), command it, wait
for the motions' metrics, and read or subscribe to its state::

    import canjoint

    with canjoint.Gateway(bus="sim") as gw:
        metrics = gw.step(0.1, duration_s=3.0).wait()
        print(metrics["rise_time_s"], gw.state.q_rad)

Every way out of a run ends in the server's safe stop: ``close()``, the end of the ``with``
block, an exception in it, Ctrl-C during a wait, and the interpreter's exit.
See docs/python.md in the repository.
"""

import atexit
import weakref

from ._canjoint import (
    BusError,
    CanjointError,
    ConfigError,
    FaultError,
    Motion,
    RefusedError,
    State,
    Subscription,
)
from ._canjoint import Gateway as _Gateway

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

# Every gateway not yet closed: closed (the safe stop) when the interpreter exits.
_open = weakref.WeakSet()


class Gateway(_Gateway):
    __doc__ = _Gateway.__doc__
    __slots__ = ()

    def __init__(self, bus="sim", protocol="odrive", nodes=None, config=None, arm=None, **options):
        """Opens the run (see the class's doc); ``options``: compensation, k_mu, rate_hz,
        faults, seed, payload_kg, real_time, candump. A gateway left open is closed (the safe
        stop) when the interpreter exits."""
        _open.add(self)


def _close_all():
    for gateway in list(_open):
        gateway.close()


atexit.register(_close_all)
