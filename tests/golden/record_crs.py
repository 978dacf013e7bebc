"""Record the reference outputs of the CRS A465 kinematics, ``crs_a465_reference.npz``.

The reference was recorded from the pre-kernel implementation of ``CrsA465`` (the
component-wise code over Python floats for one pose and numpy arrays for a batch) at commit
563e1c4 (the module was unchanged up to 3f640f0, where this was run), before the numba
kernels replaced it.  ``tests/test_crs_a465.py``
(``test_kernels_reproduce_pre_kernel_reference``) runs the same cases through today's
``CrsA465`` and compares.  Re-running this script records whatever implementation is
importable, so re-record only for an intended change of behaviour, and say which in the
commit; to re-create the original, run it in a checkout of 563e1c4.

What is recorded, and why it is not simply every output array: the cases are several
thousand poses and an inverse alone is 48 doubles of full entropy per pose, far more than a
golden file should weigh.  So, per case and function,

* the one-pose result (``forward(q)``, ``jacobian(q)``, ``inverse(T)``, ``select(Q, q_prev)``
  called with one pose) as an 8-byte BLAKE2b digest of its float64 bytes (NaN made the one
  quiet NaN first, so only the NaN pattern counts, not NaN payloads; -0.0 stays distinct):
  a bit-identity check of every case;
* the batch result (one call with all cases stacked) as its difference from the one-pose
  result in units in the last place (int64 difference of the bit patterns; almost all zero,
  so it compresses to nearly nothing).  Given one-pose results that match the digests, this
  rebuilds the batch result exactly;
* the full one-pose values of every 40th case, to show numbers when a digest differs.

Inputs: the random ones come from SplitMix64 in integer arithmetic and the derived ones
from elementwise IEEE operations (+ - * / sqrt, exactly rounded in every numpy), so they
are the same on every machine; their digest is stored and checked.  Inputs that need
sin/cos/atan2 (singular and special configurations) are stored as they are.  The
transforms fed to ``inverse`` are the recorded one-pose ``forward`` outputs (and edits of
them), the candidates fed to ``select`` the one-pose ``inverse`` outputs, so a test run
derives them from its own, digest-checked, results.

    PYTHONPATH=. python tests/golden/record_crs.py
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
PATH = HERE / "crs_a465_reference.npz"
#: Every SUBSET-th case keeps its full one-pose values in the file (diagnostics only).
SUBSET = 40
_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def uniform(seed: int, shape) -> np.ndarray:
    """Deterministic uniform floats in [0, 1): SplitMix64 of counters, top 53 bits."""
    n = int(np.prod(shape))
    with np.errstate(over="ignore"):  # uint64 arithmetic is modulo 2**64 by design
        z = (np.arange(1, n + 1, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
             + np.uint64(seed * 0x632BE59BD9B4E019 & 0xFFFFFFFFFFFFFFFF)) & _M64
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
        z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)).astype(np.float64) * 2.0**-53).reshape(shape)


def canonical(x: np.ndarray) -> np.ndarray:
    """float64 C array with every NaN replaced by the one quiet NaN (payloads ignored)."""
    x = np.array(x, dtype=np.float64, order="C")
    x[np.isnan(x)] = np.nan
    return x


def digests(rows: np.ndarray) -> np.ndarray:
    """(N,) uint64: BLAKE2b-64 of each case's canonical float64 bytes."""
    rows = canonical(rows).reshape(len(rows), -1)
    return np.frombuffer(b"".join(hashlib.blake2b(r.tobytes(), digest_size=8).digest()
                                  for r in rows), dtype="<u8").copy()


def ulps(batch: np.ndarray, single: np.ndarray) -> np.ndarray:
    """int64 bit-pattern difference batch - single (modulo 2**64), of canonical values."""
    with np.errstate(over="ignore"):
        return canonical(batch).view(np.int64) - canonical(single).view(np.int64)


def from_ulps(single: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ulps`: the batch values from the one-pose values and the delta."""
    with np.errstate(over="ignore"):
        return (canonical(single).view(np.int64) + delta).view(np.float64)


def special_inputs(arm) -> dict[str, np.ndarray]:
    """The stored inputs: singular and limit configurations whose values need sin/cos/atan2
    (computed once here with Python's math, then kept as numbers)."""
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    a2, d1, d4, d6 = arm.a2, arm.d1, arm.d4, arm.d6
    q = lo + (hi - lo) * uniform(101, (520, 6))
    # Wrist: exactly singular, either side of the 1e-12 (inverse) and 1e-9 (select) thresholds.
    t5 = [0.0, -0.0, math.pi, -math.pi, 1e-13, -1e-10, 1e-9, -1e-9, 0.999e-9, 1.001e-9,
          1e-12, 0.9e-12, 1.1e-12, -1e-12, 5e-324, 1e-300, math.pi - 1e-12, 2e-9, -2e-9, 1e-6]
    q[:120, 4] = np.tile(t5, 6)
    # Elbow: cos(theta3) = 0 (D = +-1, the reach sphere) and near it.
    q[120:170, 2] = np.tile([math.pi / 2, 3 * math.pi / 2, math.pi / 2 + 1e-12, -math.pi / 2,
                             math.pi / 2 - 1e-9], 10)
    q[170:210, 3] = np.tile([math.pi, -math.pi], 20)
    q[210:250, 5] = np.tile([math.pi, -math.pi], 20)
    q[250:314] = np.where((np.arange(64)[:, None] >> np.arange(6)) % 2, hi, lo)  # corners
    q[314:378] = np.where((np.arange(64)[:, None] >> np.arange(6)) % 2, hi + 1e-9, lo - 2e-9)
    q[378] = arm.ROBOT_ZERO_OFFSET
    q[379] = 0.0
    q[380] = -0.0
    q[381] = [math.pi / 2, math.pi / 2, math.pi / 2, math.pi, 0.0, -math.pi]
    # Shoulder: theta2 with a2 C2 + d4 S23 = 0 puts the wrist centre on z0 (rho ~ 0).
    for i in range(382, 440):
        s3, c3 = math.sin(q[i, 2]), math.cos(q[i, 2])
        q[i, 1] = math.atan2(a2 + d4 * s3, -d4 * c3) % math.pi
    q[420:440, 4] = np.tile([0.0, 1e-10, -0.5, 0.5], 5)  # and the wrist singular with it
    # Beyond the joint limits (forward and jacobian take any finite angle).
    q[440:520] = -10.0 + 20.0 * uniform(102, (80, 6))
    # Poses with the wrist centre exactly on the J1 axis, tool axis +-z0, any heading.
    axis = []
    for k, h in enumerate(np.linspace(-0.6, 0.6, 25).tolist()):
        a = 0.45 * k
        T = np.eye(4)
        T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
        if k % 2:
            T[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # tool pointing down
        T[:3, 3] = [0.0, 0.0, d1 + h + d6 * T[2, 2]]
        axis.append(T)
    return {"q_special": q, "T_axis": np.array(axis)}


def joint_inputs(arm, special) -> np.ndarray:
    """(N, 6) inputs of forward and jacobian: random in limits, then the special ones."""
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    return np.concatenate([lo + (hi - lo) * uniform(1, (2200, 6)), special["q_special"]])


def transform_inputs(arm, T_fwd, special) -> np.ndarray:
    """(M, 4, 4) inputs of inverse from the one-pose forward outputs ``T_fwd``: the poses
    themselves, then out of reach, in the hole around the shoulder, on and just beyond the
    reach sphere, with a slightly non-orthonormal rotation, and wrist centres on the axis."""
    a2, d1, d4, d6 = arm.a2, arm.d1, arm.d4, arm.d6
    far, hole, edge, skew = (T_fwd[s].copy() for s in (slice(0, 300), slice(300, 420),
                                                       slice(420, 580), slice(580, 700)))
    far[:, :3, 3] *= (1.0 + 3.0 * np.arange(300) / 299.0)[:, None]  # mostly out of reach
    # Wrist centre on the shoulder, and off it by 1e-13 .. 0.03 m (the hole is 25.4 mm).
    off = np.repeat([0.0, 1e-13, 1e-6, 0.02, 0.0253, 0.0255], 20)[:, None] * [0.6, 0.8, 0.0]
    hole[:, :3, 3] = hole[:, :3, 2] * d6 + [0.0, 0.0, d1] + off
    # Wrist centre exactly on the reach sphere (D = +-1), just inside and just beyond it.
    pc = edge[:, :3, 3] - d6 * edge[:, :3, 2] - [0.0, 0.0, d1]
    u = pc / np.sqrt(pc[:, 0] * pc[:, 0] + pc[:, 1] * pc[:, 1] + pc[:, 2] * pc[:, 2])[:, None]
    radius = np.repeat([a2 + d4, d4 - a2, a2 + d4 + 1e-9, d4 - a2 - 1e-9, a2 + d4 - 1e-13,
                        a2 + d4 + 1e-13, d4 - a2 + 1e-13, d4 - a2 - 1e-13], 20)[:, None]
    edge[:, :3, 3] = u * radius + [0.0, 0.0, d1] + d6 * edge[:, :3, 2]
    # Rotations off orthonormal by ~1e-7 (accepted, tolerance 1e-6): used as given.
    skew[:, :3, :3] += 2e-7 * (uniform(3, (120, 3, 3)) - 0.5)
    return np.concatenate([T_fwd, far, hole, edge, skew, special["T_axis"]])


def select_inputs(arm, q_fwd, Q_inv) -> tuple[np.ndarray, np.ndarray]:
    """((K, 8, 6), (K, 6)) inputs of select: the one-pose inverse outputs ``Q_inv`` with a
    q_prev near the generating q, anywhere in limits or at the +-pi equivalents; then
    arbitrary candidates with NaN entries and rows, angles beyond +-2 pi, on and around the
    limits, at the wrist singularity, identical and tied candidates."""
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    two_pi = 2.0 * math.pi
    n_q, n_inv = len(q_fwd), len(Q_inv)
    rand_q = lo + (hi - lo) * uniform(4, (n_inv, 6))
    qp = rand_q.copy()
    near = slice(0, 1200)  # Q_inv[:n_q] come from q_fwd in order
    qp[near] = q_fwd[near] + 0.04 * (uniform(5, (1200, 6)) - 0.5)
    qp[1200:n_q:2] = q_fwd[1200:n_q:2]  # exactly the generating q
    pick = uniform(6, (n_inv, 2))
    qp[::5, 3] = np.where(pick[::5, 0] < 0.5, math.pi, -3.1)
    qp[::5, 5] = np.where(pick[::5, 1] < 0.5, -math.pi, 3.1)
    n = 1600
    R = -8.0 + 16.0 * uniform(7, (n, 8, 6))
    R[uniform(8, (n, 8, 6)) < 0.03] = np.nan
    R[uniform(9, (n, 8)) < 0.1] = np.nan
    edges = np.stack([lo, hi, lo - 1e-9, hi + 1e-9, lo - 2e-9, hi + 2e-9, lo + two_pi,
                      hi - two_pi, lo - two_pi, hi + two_pi, np.full(6, math.pi),
                      np.full(6, -math.pi), np.full(6, 3 * math.pi), np.zeros(6)])
    mask = uniform(10, (n, 8, 6)) < 0.3
    which = (uniform(11, (n, 8, 6)) * len(edges)).astype(int)
    R[mask] = edges[which[mask], np.nonzero(mask)[2]]
    wrist = np.array([0.0, math.pi, -math.pi, 1e-10, -2e-9, 1e-9, -1e-9, 0.999e-9, -0.0])
    R[::3, :, 4] = wrist[(uniform(12, (len(R[::3]), 8)) * len(wrist)).astype(int)]
    R[::4, 1] = R[::4, 0]  # identical candidates
    R[::7, 1] = R[::7, 0] + [0.1, 0, 0, 0, 0, 0]  # a tie in distance, not in effort
    R[::7, 2] = R[::7, 0] + [0, 0, 0, 0, 0, 0.1]
    R[::11, 3] = R[::11, 0] + [0, 0, 0, 0, 0, 0.1 + 5e-10]  # ties within 1e-9, and not
    R[::11, 4] = R[::11, 0] + [0, 0, 0, 0, 0, 0.1 + 2e-9]
    Rp = np.where(uniform(13, (n, 1)) < 0.5, R[:, 0], lo + (hi - lo) * uniform(14, (n, 6)))
    Rp = np.where(np.isnan(Rp), lo + (hi - lo) * uniform(15, (n, 6)), Rp)
    Rp[::9, 3] = Rp[::9, 5] = 0.0  # J4/J6 at -pi and pi equally near: the first wins
    return np.concatenate([Q_inv, R]), np.concatenate([qp, Rp])


def run(arm, special) -> dict[str, np.ndarray]:
    """Every case through ``arm``'s public API, one pose at a time and as one batch."""
    q = joint_inputs(arm, special)
    out = {"q": q}
    out["forward"] = np.array([arm.forward(x) for x in q])
    out["forward_batch"] = arm.forward(q)
    out["jacobian"] = np.array([arm.jacobian(x) for x in q])
    out["jacobian_batch"] = arm.jacobian(q)
    T = transform_inputs(arm, out["forward"], special)
    out["T"] = T
    out["inverse"] = np.array([arm.inverse(x) for x in T])
    out["inverse_batch"] = arm.inverse(T)
    Q, qp = select_inputs(arm, q, out["inverse"])
    out["Q"], out["q_prev"] = Q, qp
    out["select"] = np.array([arm.select(a, b) for a, b in zip(Q, qp, strict=True)])
    out["select_batch"] = arm.select(Q, qp)
    return out


#: (output, its input) of each recorded function.
FUNCTIONS = {"forward": "q", "jacobian": "q", "inverse": "T", "select": "Q"}


def record(arm) -> dict[str, np.ndarray]:
    """The arrays of the reference file (see the module docstring)."""
    special = special_inputs(arm)
    res = run(arm, special)
    ref = dict(special)
    ref["input_digest"] = np.concatenate([digests(res[k].reshape(1, -1))
                                          for k in ("q", "T", "Q", "q_prev")])
    for name in FUNCTIONS:
        ref[f"{name}_digest"] = digests(res[name])
        ref[f"{name}_batch_ulps"] = ulps(res[f"{name}_batch"], res[name])
        ref[f"{name}_subset"] = res[name][::SUBSET]
    return ref


def main() -> None:
    from twin.kinematics.crs_a465 import CrsA465

    ref = record(CrsA465())
    np.savez_compressed(PATH, **ref)
    sizes = {k: len(v) for k, v in ref.items() if k.endswith("_digest")}
    print(f"{PATH}: {PATH.stat().st_size / 1e3:.0f} kB, cases {sizes}")


if __name__ == "__main__":
    main()
