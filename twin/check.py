"""``twin check``: a one-screen summary of the kinematic self-checks.

Each check measures a number on freshly sampled poses and compares it with a stated limit,
so the summary shows how far inside its limit each property holds (the test suite asserts
the same properties in more detail).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import (
    DEXTEROUS_HALF_EXTENTS,
    CrsA465,
    HapticMaster,
    exp_so3,
    matrix_to_quat,
    pose_error,
    quat_to_matrix,
    rotx,
)


@dataclass
class Check:
    name: str
    value: float
    limit: float
    unit: str = ""
    lower_is_better: bool = True

    @property
    def ok(self) -> bool:
        v = self.value
        within = v <= self.limit if self.lower_is_better else v >= self.limit
        return bool(np.isfinite(v) and within)

    def line(self) -> str:
        rel = "<=" if self.lower_is_better else ">="
        flag = "ok  " if self.ok else "FAIL"
        return f"  {flag} {self.name:<52s} {self.value:10.3g} {rel} {self.limit:<8.3g} {self.unit}"


def master_checks(rng, n=2000) -> list[Check]:
    dev = HapticMaster()
    tilt = np.radians(30.0)
    T = dev.random_poses(n, rng, tilt)
    q = dev.inverse(T)
    reach = float(np.mean(np.all(np.isfinite(q), -1)))
    dp, dr = pose_error(dev.forward(q), T)
    # Jacobian against central differences of the inverse, on a subset.
    Ts, qs = T[:100], q[:100]
    J, h, cols = dev.jacobian(qs), 1e-6, []
    for k in range(6):
        Tp, Tm = Ts.copy(), Ts.copy()
        if k < 3:
            Tp[:, k, 3] += h
            Tm[:, k, 3] -= h
        else:
            w = np.eye(3)[k - 3] * h
            Tp[:, :3, :3] = exp_so3(w) @ Ts[:, :3, :3]
            Tm[:, :3, :3] = exp_so3(-w) @ Ts[:, :3, :3]
        cols.append((dev.inverse(Tp) - dev.inverse(Tm)) / (2 * h))
    jac_err = float(np.abs(J - np.stack(cols, -1)).max() / np.abs(J).max())
    tx = dev.joint_torques(dev.home, [1, 0, 0, 0, 0, 0])
    ty = dev.joint_torques(dev.home, [0, 1, 0, 0, 0, 0])
    tz = dev.joint_torques(dev.home, [0, 0, 1, 0, 0, 0])
    sh = [1, 2, 4, 5]
    px = float(np.ptp(np.abs(tx[sh])) / np.abs(tx[sh]).max() + np.abs(tx[[0, 3, 6]]).max())
    py = float(abs(ty[0] - ty[3]) / abs(ty[0]) + np.abs(ty[sh + [6]]).max())
    pz = float(np.ptp(np.abs(tz[sh])) / np.abs(tz[sh]).max() + np.abs(tz[[0, 3, 6]]).max())
    step = 2 * np.pi / np.array([4000] * 6 + [1440])
    qm = np.round(q / step) * step
    qdp, qdr = pose_error(dev.forward(qm), T)
    qb = dev.inverse(dev.dexterous_box(5, tilt))
    margin = float(dev.fivebar_distance(qb).min())
    wrist = float(dev.wrist_distance(qb).min())
    return [
        Check("master: dexterous box (+-30 deg) reachable fraction", reach, 1.0, "",
              lower_is_better=False),
        Check("master: forward(inverse(T)) position error", float(dp.max()), 1e-12, "m"),
        Check("master: forward(inverse(T)) orientation error", float(dr.max()), 1e-12, "rad"),
        Check("master: Jacobian vs finite differences (relative)", jac_err, 1e-7),
        Check("master: §6.2 pattern, force along x (mismatch)", px, 1e-9),
        Check("master: §6.2 pattern, force along y (mismatch)", py, 1e-9),
        Check("master: §6.2 pattern, force along z (mismatch)", pz, 1e-9),
        Check("master: five-bar singularity margin, tilted box", margin, 0.5, "",
              lower_is_better=False),
        Check("master: wrist singularity margin, tilted box", wrist, 0.4, "",
              lower_is_better=False),
        Check("master: pose error from encoder quantisation", float(qdp.max()), 0.5e-3, "m"),
        Check("master: orientation error from quantisation", float(np.degrees(qdr.max())), 0.5,
              "deg"),
    ]


def crs_checks(rng, n=2000) -> list[Check]:
    arm = CrsA465()
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    q = lo + (hi - lo) * rng.uniform(0.05, 0.95, (n, 6))
    T = arm.forward(q)
    Q = arm.inverse(T)
    ok = np.all(np.isfinite(Q), -1)
    Tq = arm.forward(np.where(ok[..., None], Q, 0.0))
    dp, dr = pose_error(Tq, T[:, None])
    dp, dr = np.where(ok, dp, 0.0), np.where(ok, dr, 0.0)
    dq = np.angle(np.exp(1j * (Q - q[:, None]))).__abs__().max(-1)
    found = float(np.mean(np.nanmin(dq, axis=-1) < 1e-6))
    zero = arm.forward(arm.ROBOT_ZERO_OFFSET)[2, 3]
    # select along a smooth path never jumps branch.  The path keeps clear of the shoulder
    # (wrist centre radius < -0.1 m), elbow (theta3 != 90 deg) and wrist (theta5 != 0)
    # singularities, where the branches meet and "the same branch" is undefined.
    t = np.linspace(0, 1, 400)[:, None]
    centre = np.radians([0.0, 100.0, 150.0, 0.0, 50.0, 0.0])
    amp = np.radians([60.0, 20.0, 20.0, 90.0, 25.0, 90.0])
    path = centre + amp * np.sin(2 * np.pi * t + np.arange(6))
    prev, jumps = path[0], 0
    for qi in path:
        sel = arm.select(arm.inverse(arm.forward(qi)), prev)
        jumps += int(not np.allclose(sel, qi, atol=1e-7))
        prev = sel
    return [
        Check("slave: every IK solution reproduces the pose (pos)", float(dp.max()), 1e-9, "m"),
        Check("slave: every IK solution reproduces the pose (rot)", float(dr.max()), 1e-9, "rad"),
        Check("slave: generating q among the 8 solutions (fraction)", found, 0.99, "",
              lower_is_better=False),
        Check("slave: robot zero puts the tool at d1+a2+d4+d6", abs(zero - 1.2152), 1e-12, "m"),
        Check("slave: select branch jumps along a 400-step path", float(jumps), 0.0),
    ]


def rotation_checks(rng) -> list[Check]:
    R = rotx(np.pi)  # w = 0: the thesis's A.2.3 divides by zero here
    err = float(np.abs(quat_to_matrix(matrix_to_quat(R)) - R).max())
    Rs = exp_so3(rng.normal(size=(1000, 3)))
    err2 = float(np.abs(quat_to_matrix(matrix_to_quat(Rs)) - Rs).max())
    return [
        Check("rotations: quaternion round trip at a half turn", err, 1e-12),
        Check("rotations: quaternion round trip, random", err2, 1e-12),
    ]


def model_checks(seed: int) -> list[Check]:
    """The MuJoCo models against the analytic core (issue: models cross-check)."""
    from .sim import crosscheck as cc

    fwd = cc.master_forward(n=200, seed=seed)
    clo = cc.master_closure()
    slv = cc.slave_forward(n=200, seed=seed + 2)
    steps = cc.scenes_step(seconds=5.0, seed=seed + 3)
    return [
        Check("model: master stylus vs forward, 200 poses (pos)", fwd["position"], 1e-6, "m"),
        Check("model: master stylus vs forward, 200 poses (rot)", fwd["rotation"], 1e-5, "rad"),
        Check("model: master twist vs jacobian (unit twists)", cc.master_jacobian(seed=seed + 1),
              1e-6),
        Check("model: welded stylus feels joint_torques(w), 9 poses", cc.master_statics(), 0.01),
        Check("model: loop-closure violation at rest", clo["rest"], 1e-7, "m"),
        Check("model: loop-closure violation, 0.1 m/s path", clo["motion"], 1e-5, "m"),
        Check("model: slave tool site vs forward, 200 poses", slv["position"], 1e-9, "m"),
        Check("model: slave mj_jacSite vs jacobian", slv["jacobian"], 1e-9),
        Check("model: tared F/T reads a pushed force (rel.)", cc.ft_sensor(), 0.01),
        Check("model: MuJoCo warnings, 5 s random actuation", float(sum(
            abs(v) for v in steps.values())), 0.0),
    ]


def run(seed: int = 0, models: bool = True) -> list[Check]:
    rng = np.random.default_rng(seed)
    checks = master_checks(rng) + crs_checks(rng) + rotation_checks(rng)
    return checks + (model_checks(seed) if models else [])


def main(seed: int = 0, json_path: str | None = None, models: bool = True) -> int:
    dev = HapticMaster()
    print(f"twin check: kinematic self-checks and model cross-checks (seed {seed})")
    print(f"  prototype home A1..A7 (deg): {np.round(np.degrees(dev.home), 2).tolist()}")
    print(f"  home reach {dev.home_reach * 1000:.0f} mm; dexterous box "
          f"{(2 * DEXTEROUS_HALF_EXTENTS * 1000).round().tolist()} mm (Table 4.2)")
    checks = run(seed, models=models)
    for c in checks:
        print(c.line())
    bad = [c for c in checks if not c.ok]
    print(f"{len(checks) - len(bad)} passed, {len(bad)} failed")
    if json_path is not None:
        import json

        from ._outputs import write_text_atomic

        rows = [dict(name=c.name, value=c.value, limit=c.limit, unit=c.unit,
                     lower_is_better=c.lower_is_better, ok=c.ok) for c in checks]
        # Atomic: a full disk or an interruption leaves no 0-byte or half-written file.
        write_text_atomic(json_path, json.dumps(dict(seed=seed, checks=rows,
                                                     failed=len(bad)), indent=2) + "\n")
    return 1 if bad else 0
