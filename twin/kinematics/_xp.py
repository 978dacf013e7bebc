"""What is left of the scalar/array namespaces of the component-wise kinematics.

The kinematics used to be written once over a namespace: Python floats and ``math`` for one
pose (``SCALAR``), numpy arrays for batches (``ARRAY``).  The numba kernels of
``_master_kernels`` and ``_crs_kernels`` replaced that code; only these two names remain,
because ``twin.design.workspace.planar_crossing`` still passes ``_xp.ARRAY`` to
``FiveBar._pf``, which ignores it.  Delete this module once that caller uses
``FiveBar.plane_coordinates``.
"""

from __future__ import annotations


class _Namespace:
    """A placeholder: nothing reads it any more."""

    def __init__(self, name: str):
        self.name = name

    def __repr__(self):
        return f"_xp.{self.name}"


SCALAR = _Namespace("SCALAR")
ARRAY = _Namespace("ARRAY")
