"""Studies of the network teleoperation (issue 11; docs/network.md): the measures of one
run (``measures``), the stability bound of the direct architecture's loop (``stability``)
and the delay study ``twin study delay`` (``delay``).  Plain numpy: nothing here is
numba-compiled (twin/_jit.py keeps ``study`` out of the kernels' cache key)."""

from .measures import NetworkMeter, network_measures

__all__ = ["NetworkMeter", "network_measures"]
