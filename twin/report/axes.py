"""Which sensor axis is which master axis: the F/T frame mapped into the master base {B}.

The loop renders the sensed force at the master as (twin/teleop/kernel.py, the slave wrench
rotated into {B} by ``twin.controllers.mapping.map_wrench``)::

    f_B = R_map^T  R_0_6(q_s)  R_6_ft  f_ft

with ``R_6_ft`` = I (the sensor site has the axes of {6}: models/crs_a465.xml), ``R_0_6``
the slave tool's orientation (logged as ``/slave/pose``) and ``R_map`` the master-to-slave
map (``R_MAP_DEFAULT``).  At the ready pose ``R_0_6 = diag(1, -1, -1)``, so

    master x = +Fy,   master y = -Fz,   master z = -Fx   (sensor frame)

and the force-feedback scenario's pushes along master x, y, z read as Fy, -Fz, -Fx.  The
report evaluates the product on the logged tool orientation and checks it against the log:
the rotation that best maps ``/slave/wrench`` onto ``/master/wrench_cmd`` (their scale
removed) must be the same to within a degree or so.
"""

from __future__ import annotations

import math

import numpy as np

from twin.controllers.mapping import R_MAP_DEFAULT

AXES = "xyz"


def sensor_to_master(R_0_6: np.ndarray) -> np.ndarray:
    """``R_map^T R_0_6 R_6_ft`` (3, 3): a sensor-frame vector in {B}, for one tool
    orientation ``R_0_6`` (3, 3)."""
    return R_MAP_DEFAULT.T @ R_0_6


def signed_permutation(R: np.ndarray) -> np.ndarray:
    """The signed permutation matrix nearest ``R`` (each row's largest entry, as +-1)."""
    P = np.zeros((3, 3))
    for i in range(3):
        j = int(np.argmax(np.abs(R[i])))
        P[i, j] = math.copysign(1.0, R[i, j])
    return P


def angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    """Angle (deg) of the rotation ``A^T B``."""
    c = (np.trace(A.T @ B) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def fit_rotation(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, float]:
    """Rotation R and scale s minimising ``|dst - s R src|`` over the rows of (N, 3)
    ``src`` and ``dst`` (Kabsch, with the reflection excluded)."""
    U, _, Vt = np.linalg.svd(src.T @ dst)
    d = math.copysign(1.0, float(np.linalg.det(Vt.T @ U.T)))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    s = float(np.sum(dst * (src @ R.T)) / np.sum(src * src))
    return R, s


def describe(P: np.ndarray) -> list[str]:
    """``["master x = +Fy", ...]`` of a signed permutation (rows: master axes)."""
    out = []
    for i in range(3):
        j = int(np.argmax(np.abs(P[i])))
        out.append(f"master {AXES[i]} = {'+' if P[i, j] > 0 else '-'}F{AXES[j]}")
    return out


def sensor_name(P: np.ndarray, master_axis: int) -> tuple[str, int, float]:
    """(``"Fy"``, sensor axis index, sign) that a force along master axis ``master_axis``
    reads as."""
    j = int(np.argmax(np.abs(P[master_axis])))
    return f"F{AXES[j]}", j, float(P[master_axis, j])


def mapping(R_0_6_mean: np.ndarray, f_sensor=None, f_master=None) -> dict:
    """The mapping of a run: the code's product on the mean logged tool orientation, its
    nearest signed permutation, and (given the sensed and rendered forces of the loaded
    samples, (N, 3) each) the rotation fitted from the log and its angle to the product."""
    R = sensor_to_master(R_0_6_mean)
    P = signed_permutation(R)
    out = {"matrix": [[round(float(v), 4) for v in row] for row in R],
           "permutation": P.astype(int).tolist(), "text": describe(P),
           "formula": "f_B = R_map^T R_0_6 R_6_ft f_ft, R_6_ft = I (sensor axes = {6})"}
    if f_sensor is not None and len(f_sensor) >= 3:
        Rf, s = fit_rotation(np.asarray(f_sensor), np.asarray(f_master))
        out["fitted_matrix"] = [[round(float(v), 4) for v in row] for row in Rf]
        out["fitted_scale"] = s
        out["fitted_vs_formula_deg"] = angle_deg(Rf, R)
        out["fit_samples"] = len(f_sensor)
    return out
