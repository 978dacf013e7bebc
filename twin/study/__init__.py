"""Studies of the network teleoperation (issue 11; docs/network.md): the measures of one
run (``measures``), the stability bound of the direct architecture's loop (``stability``)
and the delay study ``twin study delay`` (``delay``).  Plain numpy: nothing here is
numba-compiled (twin/_jit.py keeps ``study`` out of the kernels' cache key).

Importing the package imports nothing else (``twin``'s parser registers ``study`` from
``twin.study.delay`` before its error handlers are in place); the names below are
loaded on first use."""

__all__ = ["NetworkMeter", "network_measures"]


def __getattr__(name):
    if name in __all__:
        from . import measures

        return getattr(measures, name)
    raise AttributeError(f"module 'twin.study' has no attribute {name!r}")
