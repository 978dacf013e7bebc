"""The type aliases of the public signatures, re-exported for the kinematics' modules (they
live in ``twin._types``, which imports no numba, so the CLI's start-up stays light)."""

from twin._types import AnyArray, ArrayLike, BoolArray, FloatArray, IntArray, TorqueModel

__all__ = ["AnyArray", "ArrayLike", "BoolArray", "FloatArray", "IntArray", "TorqueModel"]
