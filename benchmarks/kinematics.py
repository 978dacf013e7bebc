"""Throughput of the analytic kinematics (CRS A465 and haptic master) on one core.

A benchmark, not a test: it measures and prints, it never asserts.  Absolute times depend on
the machine and its load, so the same run also times a bare ``mujoco.mj_step`` on a small
model as a reference and reports ratios to it.

    PYTHONPATH=. python benchmarks/kinematics.py [--batch N] [--repeats R] [--json FILE]
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core; must precede the numpy import

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from twin.kinematics import (  # noqa: E402
    DEXTEROUS_HALF_EXTENTS,
    CrsA465,
    HapticMaster,
    exp_so3,
)

CONTROL_PERIOD_US = 1000.0  # the master's 1 kHz loop
CHAIN_XML = """<mujoco><option timestep="0.001"/><worldbody>{}</worldbody></mujoco>"""
LINK = ('<body pos="0 0 0.1"><joint type="hinge" axis="{}" damping="0.1"/>'
        '<geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.02"/>{}</body>')


def timed(fn, repeats):
    """Wall times (s) of ``repeats`` calls of ``fn`` after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def loop(fn, inputs):
    """A callable that calls ``fn`` once per element of ``inputs`` (each a distinct pose)."""
    def run():
        for x in inputs:
            fn(x)
    return run


def master_poses(dev, rng, n):
    """n poses in the dexterous box around home, tilted up to 30 deg about random axes."""
    p = dev.home_pose[:3, 3] + rng.uniform(-1.0, 1.0, (n, 3)) * DEXTEROUS_HALF_EXTENTS
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    T[:, :3, :3] = exp_so3(axis * rng.uniform(0.0, np.radians(30.0), (n, 1)))
    T[:, :3, 3] = p
    return T


def mj_chain(n=6):
    body = ""
    for k in range(n):  # built from the tip inwards; axes alternate y, x
        body = LINK.format(("0 1 0", "1 0 0")[k % 2], body)
    return mujoco.MjModel.from_xml_string(CHAIN_XML.format(body))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=100_000, help="batched-call size")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats per case")
    ap.add_argument("--singles", type=int, default=2_000,
                    help="distinct one-pose calls per repeat (batch-1 cases and ticks)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    n, n1, R = args.batch, min(args.singles, args.batch), args.repeats
    rng = np.random.default_rng(20240601)
    arm, dev = CrsA465(), HapticMaster()

    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    q_arm = lo + (hi - lo) * rng.uniform(0.05, 0.95, (n, 6))
    T_arm = arm.forward(q_arm)
    Q_arm = arm.inverse(T_arm)
    q_prev = q_arm + rng.normal(0.0, 0.01, q_arm.shape)

    T_dev = master_poses(dev, rng, int(n * 1.2) + 10)
    q_dev = dev.inverse(T_dev)
    ok = np.all(np.isfinite(q_dev), axis=-1)
    T_dev, q_dev = T_dev[ok][:n], q_dev[ok][:n]
    wrench = rng.normal(0.0, 1.0, (n, 6))
    ok_fraction = float(ok.mean())

    s_q_arm, s_T_arm = list(q_arm[:n1]), list(T_arm[:n1])
    s_Q_arm, s_qp_arm = list(Q_arm[:n1]), list(q_prev[:n1])
    s_q_dev, s_T_dev, s_w = list(q_dev[:n1]), list(T_dev[:n1]), list(wrench[:n1])
    m = len(q_dev)
    # MuJoCo's own forward kinematics of the arm's model, one pose per call, for scale
    from twin.sim.models import load_model, model_path

    crs_model = load_model(model_path("crs_a465"))
    crs_data = mujoco.MjData(crs_model)

    def mj_kin():
        for q in s_q_arm:
            crs_data.qpos[:6] = q
            mujoco.mj_kinematics(crs_model, crs_data)

    def tick_loop():
        for q, w in zip(s_q_dev, s_w, strict=True):
            dev.forward(q)
            dev.jacobian(q)
            dev.joint_torques(q, w)

    cases = [  # (name, batch per call, poses per repeat, callable)
        ("crs.forward", 1, n1, loop(arm.forward, s_q_arm)),
        ("crs.forward", n, n, lambda: arm.forward(q_arm)),
        ("crs.inverse (all 8)", 1, n1, loop(arm.inverse, s_T_arm)),
        ("crs.inverse (all 8)", n, n, lambda: arm.inverse(T_arm)),
        ("crs.jacobian", 1, n1, loop(arm.jacobian, s_q_arm)),
        ("crs.jacobian", n, n, lambda: arm.jacobian(q_arm)),
        ("crs.select", 1, n1, lambda: [arm.select(Q, qp) for Q, qp in zip(
            s_Q_arm, s_qp_arm, strict=True)]),
        ("crs.select", n, n, lambda: arm.select(Q_arm, q_prev)),
        ("master.forward", 1, n1, loop(dev.forward, s_q_dev)),
        ("master.forward", m, m, lambda: dev.forward(q_dev)),
        ("master.inverse", 1, n1, loop(dev.inverse, s_T_dev)),
        ("master.inverse", m, m, lambda: dev.inverse(T_dev)),
        ("master.jacobian", 1, n1, loop(dev.jacobian, s_q_dev)),
        ("master.jacobian", m, m, lambda: dev.jacobian(q_dev)),
        ("master.joint_torques", 1, n1, lambda: [dev.joint_torques(q, w) for q, w in zip(
            s_q_dev, s_w, strict=True)]),
        ("master.joint_torques", m, m, lambda: dev.joint_torques(q_dev, wrench[:m])),
        ("mujoco.mj_kinematics (crs_a465)", 1, n1, mj_kin),
        ("master tick (fwd+jac+tau)", 1, n1, tick_loop),
    ]
    results = []
    for name, batch, count, fn in cases:
        t = timed(fn, R)
        best, med = min(t) / count, statistics.median(t) / count
        results.append(dict(name=name, batch=batch, poses_per_s_best=1.0 / best,
                            poses_per_s_median=1.0 / med, us_per_pose_best=best * 1e6,
                            us_per_pose_median=med * 1e6))

    model = mj_chain()
    data = mujoco.MjData(model)
    data.qvel[:] = rng.normal(0.0, 1.0, model.nv)
    n_steps = 20_000

    def steps():
        for _ in range(n_steps):
            mujoco.mj_step(model, data)

    t = timed(steps, R)
    mj_best, mj_med = min(t) / n_steps, statistics.median(t) / n_steps
    results.append(dict(name="mujoco.mj_step (6-hinge chain)", batch=1,
                        poses_per_s_best=1.0 / mj_best, poses_per_s_median=1.0 / mj_med,
                        us_per_pose_best=mj_best * 1e6, us_per_pose_median=mj_med * 1e6))

    by = {(r["name"], r["batch"]): r for r in results}
    tick = by[("master tick (fwd+jac+tau)", 1)]
    one = {k: by[(k, 1)]["us_per_pose_best"] for k in (
        "crs.forward", "crs.jacobian", "crs.inverse (all 8)", "crs.select", "master.forward",
        "master.joint_torques")}
    goals = [
        ("CRS forward, one pose <= 3 us", one["crs.forward"], 3.0, "<="),
        ("CRS jacobian, one pose <= 3 us", one["crs.jacobian"], 3.0, "<="),
        ("CRS inverse (all 8), one pose <= 10 us", one["crs.inverse (all 8)"], 10.0, "<="),
        ("CRS select, one pose <= 5 us", one["crs.select"], 5.0, "<="),
        ("master forward, one pose <= 8 us", one["master.forward"], 8.0, "<="),
        ("master joint_torques, one pose <= 10 us", one["master.joint_torques"], 10.0, "<="),
        ("CRS forward batched >= 2,000,000 poses/s",
         by[("crs.forward", n)]["poses_per_s_best"], 2e6, ">="),
        ("CRS all-8 IK batched >= 500,000 poses/s",
         by[("crs.inverse (all 8)", n)]["poses_per_s_best"], 5e5, ">="),
        ("master forward batched >= 1,000,000 poses/s",
         by[("master.forward", m)]["poses_per_s_best"], 1e6, ">="),
    ]
    try:  # Pinocchio's figures beside ours, where it is installed (not a dependency)
        import pinocchio  # noqa: F401
        print("pinocchio is installed: time it with the same poses to compare")
    except ImportError:
        print("pinocchio: not installed (optional; the issue quotes 1.6 us forward and "
              "Jacobian of a 6R arm)")
    goals = [dict(goal=g, value=v, target=tgt,
                  status="PASS" if (v >= tgt if op == ">=" else v <= tgt) else "MISS")
             for g, v, tgt, op in goals]
    ratios = dict(
        tick_fraction_of_1ms_best=tick["us_per_pose_best"] / CONTROL_PERIOD_US,
        tick_fraction_of_1ms_median=tick["us_per_pose_median"] / CONTROL_PERIOD_US,
        tick_over_mj_step_best=tick["us_per_pose_best"] / (mj_best * 1e6),
        tick_over_mj_step_median=tick["us_per_pose_median"] / (mj_med * 1e6),
        crs_forward_batched_poses_per_mj_step=by[("crs.forward", n)]["poses_per_s_best"]
        * mj_best,
        crs_ik_batched_poses_per_mj_step=by[("crs.inverse (all 8)", n)]["poses_per_s_best"]
        * mj_best,
    )

    print(f"twin kinematics benchmark: batch {n}, {n1} single calls, best/median of {R}; "
          f"numpy {np.__version__}, mujoco {mujoco.__version__}, {platform.python_version()}, "
          f"{os.cpu_count()} cpus (1 thread)")
    print(f"master poses reachable: {ok_fraction:.1%} of the sampled box ({m} used)\n")
    print(f"{'case':<33}{'batch':>8}{'poses/s best':>15}{'poses/s med':>15}"
          f"{'us/pose best':>14}{'us/pose med':>13}")
    for r in results:
        print(f"{r['name']:<33}{r['batch']:>8}{r['poses_per_s_best']:>15,.0f}"
              f"{r['poses_per_s_median']:>15,.0f}{r['us_per_pose_best']:>14.3f}"
              f"{r['us_per_pose_median']:>13.3f}")
    print("\nratios (less sensitive to machine load than absolute times):")
    for k, v in ratios.items():
        print(f"  {k:<40}{v:>10.3f}")
    print("\ngoals (best of repeats):")
    for g in goals:
        print(f"  [{g['status']}] {g['goal']:<46} measured {g['value']:,.2f}")
    if args.json:
        meta = dict(batch=n, singles=n1, repeats=R, numpy=np.__version__,
                    mujoco=mujoco.__version__, python=platform.python_version(),
                    master_reachable_fraction=ok_fraction)
        with open(args.json, "w") as fh:
            json.dump(dict(meta=meta, results=results, ratios=ratios, goals=goals), fh,
                      indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
