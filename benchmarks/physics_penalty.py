"""What the loop's own work costs MuJoCo's step (a benchmark, not a test: it prints).

Records the free-motion loop's controls and applied forces for ``--ticks`` ticks, then
replays them open-loop on a second copy of the scene from its start state (the same
trajectory, bit for bit) with a compiled ``mj_step1``/``mj_step2`` sequence, first as it is
and then with a buffer of growing size written between the two halves (one double per
64-byte cache line), as the controller's data would pass through the caches. Compare
the replay's physics with the loop's (``benchmarks/loop_profile.py``: ``mj_step1`` +
``mj_step2``): what evicting data costs the step at most, against what the loop costs it.

    python benchmarks/loop_profile.py; python benchmarks/physics_penalty.py [--ticks N]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

import twin.teleop.kernel as K
from twin import scenarios
from twin._jit import njit
from twin.sim._mjc import F_STEP1, F_STEP2, MJ, ccall
from twin.sim.scene import Scene
from twin.teleop.loop import TeleopLoop

SIZES_KB = (0, 32, 64, 128, 256, 512, 1024)


@njit(cache=False)
def _replay(fn, lp, m_addr, d_addr, ctrl, xfrc, C, X, buf, acc):
    """``C``/``X``: the recorded ctrl and xfrc_applied of each tick, set between the halves;
    ``buf`` written (one double per cache line) there too; acc: seconds in the halves, and
    in the writes."""
    ts = np.zeros(2, dtype=np.int64)
    unit = lp[K.LP_CLOCK_S] if lp[K.LP_CLOCK_S] > 0.0 else 1.0
    for k in range(C.shape[0]):
        c0 = K._tick_clock(fn, lp, ts)
        ccall(fn[F_STEP1], (m_addr, d_addr))
        c1 = K._tick_clock(fn, lp, ts)
        for i in range(ctrl.shape[0]):
            ctrl[i] = C[k, i]
        for b in range(xfrc.shape[0]):
            for j in range(6):
                xfrc[b, j] = X[k, b, j]
        for i in range(0, buf.size, 8):
            buf[i] += 1.0
        c2 = K._tick_clock(fn, lp, ts)
        ccall(fn[F_STEP2], (m_addr, d_addr))
        c3 = K._tick_clock(fn, lp, ts)
        acc[0] += (c1 - c0 + c3 - c2) * unit
        acc[1] += (c2 - c1) * unit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=5000, help="ticks recorded and replayed")
    args = ap.parse_args()
    if args.ticks < 1:
        ap.error(f"--ticks: must be at least 1, got {args.ticks}")
    p = scenarios.parameters("free-motion", duration=args.ticks * 1e-3 + 1.0)
    cfg, script, push = scenarios.get("free-motion").build(p)
    loop = TeleopLoop(cfg, script, push)
    m, d = loop.model, loop.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    s0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    C, X = np.empty((args.ticks, m.nu)), np.empty((args.ticks, m.nbody, 6))
    for k in range(args.ticks):
        loop.run(1)
        C[k], X[k] = d.ctrl, d.xfrc_applied
    scene = Scene.load(cfg.table, hand_mass=cfg.grip.hand_mass)
    bm, bd = scene.model, scene.data
    fn = np.array(MJ.table(), dtype=np.uint64)
    addr = (np.uint64(bm._address), np.uint64(bd._address))
    print(f"free-motion physics replayed bare, {args.ticks} ticks (mj_step1 + mj_step2):")
    for kb in SIZES_KB:
        buf = np.zeros(max(8, kb * 128))
        for _ in range(2):  # the first compiles and warms
            mujoco.mj_setState(bm, bd, s0, spec)
            acc = np.zeros(2)
            _replay(fn, loop._lp, *addr, bd.ctrl, bd.xfrc_applied, C, X, buf, acc)
        if not np.array_equal(bd.qpos, d.qpos):
            raise SystemExit("replay: the trajectory differs from the loop's")
        print(f"  {kb:5d} kB written between the halves: physics {acc[0] / args.ticks * 1e6:6.2f}"
              f" us a tick (the writes {acc[1] / args.ticks * 1e6:6.2f} us)")


if __name__ == "__main__":
    main()
