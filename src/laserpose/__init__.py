"""laserpose: minimum-energy B/C poses for 5-axis 3D laser cutting.

The Python API (:mod:`laserpose.api`, docs/api.md): :func:`read_cl`, :func:`load_machine`,
:func:`optimize` and :func:`verify`, imported on first use (``import laserpose`` itself loads
neither numpy nor numba, and changes nothing in the process).

The core (``laserpose.core``: kinematics, energy, solver) is pure functions over numpy
arrays; files (``io``), the machine file (``machine``), G-code (``nc``), pictures (``report``)
and the command line (``cli``) sit at the edges and call it. The contract for every number is
``SPEC.md`` (Wu, Deng, Hu, Chinese J. Lasers 40(1) 0103005, 2013).
"""

from laserpose.version import __version__

__all__ = ["read_cl", "load_machine", "optimize", "verify", "Optimization", "__version__"]


def __getattr__(name):
    if name in __all__:
        from laserpose import api
        return getattr(api, name)
    raise AttributeError(f"module 'laserpose' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
