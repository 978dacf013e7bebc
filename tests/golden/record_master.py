"""Record the reference outputs of the master's and the five-bars' kinematics.

The reference was recorded from the pre-kernel implementation at commit 563e1c4 (the
component-wise code of ``twin/kinematics/master.py`` and ``fivebar.py`` that ran on Python
floats for one pose and on numpy arrays for a batch) into ``master_reference.npz``, before
the numba kernels replaced it; ``tests/test_master.py`` checks that the kernels reproduce
it.  Re-record only when a change of behaviour is intended, and say so in the commit.
From the repository root:

    python tests/golden/record_master.py

Inputs, all seeded, for each configuration 1, 2, 3 of ``HapticMaster``:

* ``closed``: motor angles of random stylus poses in the dexterous box tilted up to 30 deg
  (``inverse`` of ``random_poses``), float64;
* ``reading``: other closed angles quantised as the encoders report them,
  ``(counts + 0.5) * step`` with Table 4.2's 4000 counts/rev (five-bar motors) and 1440
  (roll): the readings of the 1 kHz loop, which do not close;
* ``wild``: home + N(0, 1 rad) per motor, and uniform in [-pi, pi): far from home, with large
  Jacobians, ill-conditioned J^T J and stylus tips that nearly meet;
* ``singular``: closed angles approaching singularities at distances 1e-2 .. 1e-12: the
  roll axis z3 meeting z6 (the stylus tilted about i near 114 deg), the reach boundary
  along +k (distal links stretched) and the top tip approaching its waist axis (rho -> 0);
* ``special``: exact degeneracies: all zeros, coincident elbows (config 1, q2 = q3), tips on
  the waist axes (config 2, q2 = q3 = 0), both five-bars alike.

Wrenches, one per pose, are k * 2**-10 (N, N m) with integer k.  Inverse inputs are random
poses in a box 1.5 times the dexterous one tilted up to 60 deg (partly out of reach), far
poses and poses tilted about i through the wrist singularity, coded as integer quaternions
and positions.  Five-bar inputs are the linkages of tests/test_fivebar.py plus other
assembly/working modes and linkages that reach a parallel singularity or often cannot close.

What is stored (np.savez_compressed, < 400 kB):

* the inputs (integer-coded where they are integers times a unit);
* ``digest.*``: for every quantity that must reproduce bit for bit (the one-pose outputs of
  forward with its residual, jacobian, tips, closure_residual, wrist_angles, inverse and the
  five-bar methods: a Python loop of one-pose calls, the float path of the 1 kHz loop),
  a 64-bit BLAKE2b digest per block of ``BLOCK`` poses (NaN canonicalised, see ``digest``);
  and the first ``SAMPLE`` poses of each input set as values (``sample.*``), for diagnosis;
* the values of the quantities compared within a tolerance: the one-pose ``joint_torques``
  (LAPACK dposv) and the singularity distances (numpy SVD, batched only);
* for the batched path, ``batch.*``: its difference from the one-pose path.  On the
  recording machine the old batched forward, jacobian, tips, wrist angles and five-bar
  maps equal the one-pose ones bit for bit, which ``batch_equals_single`` lists (their
  digests are the one-pose ones); inverse and joint_torques (numpy's arccos/hypot, and LU instead of
  Cholesky) differ slightly and keep ``d`` = batch - single (float32: the differences are
  ~1e-16 relative, float32 keeps 7 of their digits) plus, where only one of the two is
  NaN, the flat indices ``idx`` and the batched values ``val``.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
OUT = HERE / "master_reference.npz"
ROOT = HERE.parent.parent

#: Units of the integer-coded inputs: motor-angle offsets (rad), wrench components
#: (N, N m), five-bar end points and stylus positions (m), quaternion components (1).
Q_UNIT = 2.0 ** -12
W_UNIT = 2.0 ** -10
P_UNIT = 2.0 ** -14
QUAT_UNIT = 2.0 ** -14
#: Encoder steps (rad) of Table 4.2: 4000 counts/rev on the five-bar motors, 1440 on the roll.
STEP = 2.0 * np.pi / np.array([4000.0] * 6 + [1440.0])
#: Poses per digest block, and poses of each input set stored as values.
BLOCK = 16
SAMPLE = 3

N_CLOSED, N_READING, N_WILD = 150, 150, 200
N_INVERSE = 150
N_FIVEBAR_POINTS, N_FIVEBAR_WILD = 150, 100

MASTER_SETS = ("closed", "reading", "wild", "singular", "special")
MASTER_SINGLE = ("T", "res", "J", "wrist", "tips", "closure")  # bit for bit
FIVEBAR_SINGLE = ("fwd", "jac", "ijac", "frame", "elbows")  # bit for bit, per motor vector

PROTO = dict(l1=0.024, l2=0.170, l3=0.230, l4=0.230, l5=0.170)  # Table 4.2


def linkages():
    """The five-bars whose methods are recorded, by name."""
    from twin.kinematics import ExtendedFiveBar, FiveBar

    return {
        "general": FiveBar(**PROTO),
        "general_am-1_wm-1+1": FiveBar(**PROTO, assembly_mode=-1, working_mode=(-1, 1)),
        "modified": FiveBar.modified(0.170, 0.230, 0.230, 0.170),
        "asymmetric": FiveBar(0.015, 0.075, 0.090, 0.090, 0.075),  # Table 3.1 optimum
        "parallel": FiveBar(0.02, 0.10, 0.07, 0.07, 0.10),  # reaches a parallel singularity
        "small": FiveBar(0.05, 0.1, 0.08, 0.08, 0.1),  # often cannot close
        "extended": ExtendedFiveBar(0.170, 0.230, 0.060),
        "extended_wm-1": ExtendedFiveBar(0.170, 0.230, 0.060, working_mode=-1),
    }


# -- shared by the recorder and the parity test -----------------------------------------------
def digest(a, block: int = BLOCK) -> np.ndarray:
    """64-bit BLAKE2b digests (uint64) of ``a`` per block of ``block`` entries along axis 0.

    The float64 bytes are hashed as they are (so -0.0 differs from 0.0) except NaN, which
    is replaced by one canonical NaN: the sign and payload of a NaN are not part of the
    result (numpy, Python's math module and the x86 instructions make different ones).
    """
    a = np.array(a, dtype=np.float64, order="C")
    a[np.isnan(a)] = np.nan
    out = []
    for k in range(0, max(len(a), 1), block):
        h = hashlib.blake2b(a[k:k + block].tobytes(), digest_size=8)
        out.append(int.from_bytes(h.digest(), "little"))
    return np.array(out, dtype=np.uint64)


def set_slices(ref, prefix: str, sets) -> dict[str, slice]:
    """Slices of each input set within the concatenated inputs."""
    n = ref[prefix + "set_sizes"]
    edges = np.concatenate([[0], np.cumsum(n)])
    return {name: slice(int(a), int(b)) for name, a, b in zip(sets, edges[:-1], edges[1:],
                                                             strict=True)}


def master_inputs(ref, config: int) -> tuple[np.ndarray, np.ndarray]:
    """Motor angles (N, 7) and wrenches (N, 6) of one configuration, decoded from ``ref``."""
    p = f"c{config}."
    home = ref[p + "home"]
    q = np.concatenate([
        ref[p + "q_closed"],
        (ref[p + "q_reading_counts"].astype(np.float64) + 0.5) * STEP,
        home + ref[p + "q_wild_k"].astype(np.float64) * Q_UNIT,
        ref[p + "q_singular"],
        ref[p + "q_special"],
    ])
    return q, ref[p + "w_k"].astype(np.float64) * W_UNIT


def quat_pose(quat_k, pos_k) -> np.ndarray:
    """Poses (M, 4, 4) from integer quaternions [w, x, y, z] and positions (units above)."""
    qv = quat_k.astype(np.float64) * QUAT_UNIT
    w, x, y, z = np.moveaxis(qv / np.sqrt((qv * qv).sum(-1, keepdims=True)), -1, 0)
    T = np.zeros(qv.shape[:-1] + (4, 4))
    T[..., 0, :3] = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                             -1)
    T[..., 1, :3] = np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                             -1)
    T[..., 2, :3] = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                             -1)
    T[..., :3, 3] = pos_k.astype(np.float64) * P_UNIT
    T[..., 3, 3] = 1.0
    return T


def inverse_inputs(ref, config: int) -> np.ndarray:
    """Stylus poses (M, 4, 4) of one configuration, decoded from ``ref``."""
    return quat_pose(ref[f"c{config}.T_quat_k"], ref[f"c{config}.T_pos_k"])


def fivebar_inputs(ref, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(motor angles (N, 3), end points (M, 3)) of one linkage, decoded from ``ref``."""
    p = f"fb.{name}."
    q = np.concatenate([ref[p + "q_closed"], ref[p + "q_wild_k"].astype(np.float64) * Q_UNIT,
                        ref[p + "q_special"]])
    return q, ref[p + "p_k"].astype(np.float64) * P_UNIT


def master_single(dev, q, w) -> dict[str, np.ndarray]:
    """One-pose outputs: a Python loop of one-pose calls, as the 1 kHz loop makes them."""
    out = {k: [] for k in MASTER_SINGLE + ("tau",)}
    for qi, wi in zip(q, w, strict=True):
        T, r = dev.forward(qi, return_residual=True)
        out["T"].append(T)
        out["res"].append(r)
        out["J"].append(dev.jacobian(qi))
        out["tau"].append(dev.joint_torques(qi, wi))
        out["wrist"].append(dev.wrist_angles(qi))
        out["tips"].append(np.stack(dev.tips(qi)))
        out["closure"].append(dev.closure_residual(qi))
    return {k: np.stack(v) for k, v in out.items()}


def master_batch(dev, q, w) -> dict[str, np.ndarray]:
    """Batched outputs over all poses at once (the design study's calls)."""
    T, r = dev.forward(q, return_residual=True)
    return dict(T=T, res=r, J=dev.jacobian(q), tau=dev.joint_torques(q, w),
                wrist=dev.wrist_angles(q), tips=np.stack(dev.tips(q), -2),
                closure=dev.closure_residual(q))


def master_distances(dev, q) -> np.ndarray:
    """(N, 3): fivebar_distance, wrist_distance, singularity_distance (batched only)."""
    return np.stack([dev.fivebar_distance(q), dev.wrist_distance(q),
                     dev.singularity_distance(q)], -1)


def fivebar_single(fb, q, p) -> dict[str, np.ndarray]:
    """One-pose outputs of a five-bar's methods (``inv`` over the end points ``p``)."""
    out = {k: [] for k in FIVEBAR_SINGLE + ("inv",)}
    for qi in q:
        out["fwd"].append(fb.forward(qi))
        out["jac"].append(fb.jacobian(qi))
        out["ijac"].append(fb.inverse_jacobian(qi))
        out["frame"].append(fb.distal_frame(qi))
        if hasattr(fb, "elbows"):
            out["elbows"].append(np.stack(fb.elbows(qi)))
    for pi in p:
        out["inv"].append(fb.inverse(pi))
    return {k: np.stack(v) for k, v in out.items() if v}


def fivebar_batch(fb, q, p) -> dict[str, np.ndarray]:
    """Batched outputs of a five-bar's methods."""
    out = dict(fwd=fb.forward(q), jac=fb.jacobian(q), ijac=fb.inverse_jacobian(q),
               frame=fb.distal_frame(q), inv=fb.inverse(p))
    if hasattr(fb, "elbows"):
        out["elbows"] = np.stack(fb.elbows(q), -2)
    return out


def delta(batch: np.ndarray, single: np.ndarray) -> dict[str, np.ndarray]:
    """The batched outputs relative to the one-pose ones (see the module docstring)."""
    with np.errstate(invalid="ignore"):
        d = np.where(np.isfinite(batch) & np.isfinite(single), batch - single, 0.0)
    idx = np.flatnonzero(np.isnan(batch) != np.isnan(single))
    return dict(d=d.astype(np.float32), idx=idx.astype(np.int32), val=batch.ravel()[idx])


def batch_from(single: np.ndarray, ref, key: str) -> np.ndarray:
    """The recorded batched output, rebuilt from the one-pose values and ``delta``."""
    with np.errstate(invalid="ignore"):
        b = single + ref[key + ".d"].astype(np.float64)
    b.ravel()[ref[key + ".idx"]] = ref[key + ".val"]
    return b


# -- input generation -------------------------------------------------------------------------
def _singular_angles(dev) -> np.ndarray:
    """Closed motor angles approaching the wrist, reach and waist-axis singularities."""
    from scipy.optimize import brentq, minimize_scalar

    from twin.kinematics import exp_so3

    eps = 10.0 ** -np.arange(2.0, 12.5, 1.0)
    rows = []

    def tilted(a):
        T = dev.home_pose.copy()
        T[:3, :3] = exp_so3([a, 0.0, 0.0])
        return T

    best = minimize_scalar(lambda a: float(dev.wrist_distance(dev.inverse(tilted(a)))),
                           bounds=np.radians([100.0, 130.0]), method="bounded",
                           options={"xatol": 1e-12})
    for e in eps:
        rows.append(dev.inverse(tilted(best.x - e)))
        rows.append(dev.inverse(tilted(best.x + e)))

    def reach_ok(z):
        T = dev.home_pose.copy()
        T[2, 3] = z
        return np.all(np.isfinite(dev.inverse(T)))

    zmax = brentq(lambda z: 1.0 if reach_ok(z) else -1.0, dev.home_reach, 1.0, xtol=1e-15)
    for e in eps:
        T = dev.home_pose.copy()
        T[2, 3] = zmax - e
        rows.append(dev.inverse(T))

    for e in eps:  # top tip near its waist axis (y = l6, z = 0): O6 = (x, l6 - l7 + e, e)
        for x in (0.25, -0.25):
            T = np.eye(4)
            T[:3, 3] = [x, dev.l6 - dev.l7 + e, e]
            rows.append(dev.inverse(T))
    q = np.stack(rows)
    return q[np.all(np.isfinite(q), -1)]


def _special_angles(dev) -> np.ndarray:
    h = dev.home
    rows = [np.zeros(7), h.copy(), np.full(7, np.pi / 2), np.array([0, np.pi, 0] * 2 + [0.0])]
    e = h.copy()
    e[1] = e[2] = 1.3  # config 1: coincident elbows (d = 0)
    e[4] = e[5] = 0.0
    rows.append(e)
    w = h.copy()
    w[1:3] = w[4:6] = 0.0  # config 2: tips on the waist axes (rho = 0)
    rows.append(w)
    t = h.copy()
    t[3:6] = t[0:3]  # both five-bars alike
    rows.append(t)
    return np.stack(rows)


def _pose_codes(rng, n, centre, half, tilt):
    """Integer quaternions (n, 4) within ``tilt`` of identity and positions (n, 3)."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    a = rng.uniform(0, tilt, (n, 1))
    quat = np.concatenate([np.cos(a / 2), np.sin(a / 2) * axis], -1)
    pos = centre + rng.uniform(-1, 1, (n, 3)) * half
    return np.round(quat / QUAT_UNIT).astype(np.int16), np.round(pos / P_UNIT).astype(np.int16)


def _store_single(ref, prefix, single, slices):
    for key, v in single.items():
        if key == "tau":
            ref[prefix + "single.tau"] = v
            continue
        ref[prefix + "digest." + key] = np.concatenate([digest(v[s]) for s in slices.values()])
        ref[prefix + "sample." + key] = np.concatenate([v[s][:SAMPLE] for s in slices.values()])


def _store_batch(ref, prefix, batch, single, exact):
    same = []
    for key, b in batch.items():
        if key in exact and np.array_equal(b, single[key], equal_nan=True):
            same.append(key)  # its digests are those of the one-pose path
            continue
        for part, a in delta(b, single[key]).items():
            ref[prefix + "batch." + key + "." + part] = a
    if same:
        ref[prefix + "batch_equals_single"] = np.array(same)


def record() -> dict[str, np.ndarray]:
    from twin.kinematics import DEXTEROUS_HALF_EXTENTS, HapticMaster

    ref: dict[str, np.ndarray] = {}
    for config in (1, 2, 3):
        dev = HapticMaster(config)
        rng = np.random.default_rng(1000 + config)
        p = f"c{config}."
        ref[p + "home"] = dev.home
        ref[p + "q_closed"] = dev.inverse(dev.random_poses(N_CLOSED, rng))
        q_true = dev.inverse(dev.random_poses(N_READING, rng))
        ref[p + "q_reading_counts"] = np.floor(q_true / STEP).astype(np.int32)
        k = np.concatenate([rng.normal(0.0, 1.0, (N_WILD // 2, 7)),
                            rng.uniform(-np.pi, np.pi, (N_WILD - N_WILD // 2, 7)) - dev.home])
        ref[p + "q_wild_k"] = np.round(k / Q_UNIT).astype(np.int16)
        ref[p + "q_singular"] = _singular_angles(dev)
        ref[p + "q_special"] = _special_angles(dev)
        sizes = [len(ref[p + k]) for k in ("q_closed", "q_reading_counts", "q_wild_k",
                                           "q_singular", "q_special")]
        ref[p + "set_sizes"] = np.array(sizes)
        ref[p + "w_k"] = rng.integers(-4096, 4097, (sum(sizes), 6)).astype(np.int16)
        q, w = master_inputs(ref, config)
        sl = set_slices(ref, p, MASTER_SETS)
        s = master_single(dev, q, w)
        _store_single(ref, p, s, sl)
        _store_batch(ref, p, master_batch(dev, q, w), s, MASTER_SINGLE)
        ref[p + "distances"] = master_distances(dev, q)
        # one pose, many wrenches (the design study's torque maps): identity and random
        sel = np.r_[0:3, sl["reading"].start:sl["reading"].start + 2,
                    sl["wild"].start:sl["wild"].start + 2, sl["singular"].start + 3,
                    sl["singular"].stop - 2]
        Wr = rng.integers(-4096, 4097, (6, 6)).astype(np.int16)
        ref[p + "many.index"] = sel
        ref[p + "many.W_k"] = Wr
        ref[p + "many.eye"] = np.stack([dev.joint_torques(qi, np.eye(6)) for qi in q[sel]])
        ref[p + "many.random"] = np.stack([dev.joint_torques(qi, Wr * W_UNIT) for qi in q[sel]])
        # inverse
        codes = [_pose_codes(rng, N_INVERSE, dev.home_pose[:3, 3],
                             1.5 * DEXTEROUS_HALF_EXTENTS, np.radians(60.0)),
                 _pose_codes(rng, 20, dev.home_pose[:3, 3], 0.6, np.pi)]
        a = np.radians([110.0, 113.0, 113.5, 114.0, 114.2, 114.5, 115.0, 118.0, 90.0, 180.0])
        quat = np.stack([np.cos(a / 2), np.sin(a / 2), 0 * a, 0 * a], -1)
        pos = np.broadcast_to(dev.home_pose[:3, 3], (len(a), 3))
        codes.append((np.round(quat / QUAT_UNIT).astype(np.int16),
                      np.round(pos / P_UNIT).astype(np.int16)))
        ref[p + "T_quat_k"] = np.concatenate([c[0] for c in codes])
        ref[p + "T_pos_k"] = np.concatenate([c[1] for c in codes])
        T = inverse_inputs(ref, config)
        qi = np.stack([dev.inverse(Ti) for Ti in T])
        ref[p + "digest.inverse"] = digest(qi)
        ref[p + "sample.inverse"] = qi[:SAMPLE]
        _store_batch(ref, p, dict(inverse=dev.inverse(T)), dict(inverse=qi), ())
    for name, fb in linkages().items():
        rng = np.random.default_rng(sum(map(ord, name)))  # stable across runs (not hash())
        p = f"fb.{name}."
        reach = min(fb.l2 + fb.l3, fb.l5 + fb.l4)
        n = N_FIVEBAR_POINTS
        r = rng.uniform(0.2, 1.05, n) * reach
        phi, q1 = rng.uniform(0.0, np.pi, n), rng.uniform(-np.pi, np.pi, n)
        pts = np.stack([r * np.cos(phi), r * np.sin(phi) * np.cos(q1),
                        r * np.sin(phi) * np.sin(q1)], -1)
        ref[p + "p_k"] = np.round(pts / P_UNIT).astype(np.int16)
        qc = fb.inverse(ref[p + "p_k"].astype(np.float64) * P_UNIT)
        ref[p + "q_closed"] = qc[np.all(np.isfinite(qc), -1)]
        ref[p + "q_wild_k"] = np.round(rng.uniform(-np.pi, np.pi, (N_FIVEBAR_WILD, 3)) / Q_UNIT
                                       ).astype(np.int16)
        ref[p + "q_special"] = np.array([[0.0, 0.0, 0.0], [np.pi / 2, np.pi, 0.0],
                                         [np.pi / 2, 1.3, 1.3], [0.0, np.pi / 2, np.pi / 2],
                                         [1.0, 2.0, 2.0]])
        q, pts = fivebar_inputs(ref, name)
        s = fivebar_single(fb, q, pts)
        for key, v in s.items():
            ref[p + "digest." + key] = digest(v)
            ref[p + "sample." + key] = v[:SAMPLE]
        _store_batch(ref, p, fivebar_batch(fb, q, pts), s, FIVEBAR_SINGLE)
        ref[p + "distance"] = fb.singularity_distance(q)
    return ref


def main() -> None:
    sys.path.insert(0, str(ROOT))
    with np.errstate(all="ignore"):
        ref = record()
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, check=True,
                                capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    ref["recorded_at_commit"] = np.array(commit)
    np.savez_compressed(OUT, **ref)
    exact = [str(x) for k in ref if k.endswith("batch_equals_single") for x in ref[k]]
    nan = {k: len(v) for k, v in ref.items() if k.endswith(".idx") and len(v)}
    print(f"{len(ref)} arrays -> {OUT} ({OUT.stat().st_size / 1e3:.0f} kB); batched path bit "
          f"for bit equal to one-pose: {sorted(set(exact))}; NaN patterns differ in {nan}")


if __name__ == "__main__":
    main()
