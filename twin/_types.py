"""Type aliases of the public signatures (``numpy.typing``), shared by every package
(kinematics, hardware, controllers, sim, design, ...); imports no numba.

Inputs that accept anything array-like (lists, scalars, arrays of another dtype) are
:data:`ArrayLike`; results are float64, int64 or bool arrays.  Annotations only: nothing
here is checked at run time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: A float64 array (angles, poses, Jacobians, torques, ...).
FloatArray = NDArray[np.float64]
#: An int64 array (encoder counts, D/A codes, element ids, ...).
IntArray = NDArray[np.int64]
#: A bool array (saturation and limit flags, ...).
BoolArray = NDArray[np.bool_]
#: An array of any dtype (a record's fields, a reordering of any values).
AnyArray = NDArray[Any]
#: Joint torques of a model at joint angles, ``tau = model(q)`` (e.g. a gravity model).
TorqueModel = Callable[[FloatArray], FloatArray]

__all__ = ["AnyArray", "ArrayLike", "BoolArray", "FloatArray", "IntArray", "TorqueModel"]
