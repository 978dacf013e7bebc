"""Table 3.1 on one core: GII culling vs exhaustive search, times and evaluation counts.

A benchmark, not a test: it measures and prints, it never asserts.  The full Table 3.1 grid
(299,475 designs, 0.5 cm) is culled on both workspaces of ``twin.design.table31`` with both
bound updates ((2.16), (2.21)) and both point orders, and with ``--bound tight``
(``twin.design.tight``), then verified exhaustively.

    PYTHONPATH=. python benchmarks/design.py [--json FILE] [--no-exhaustive]
        [--resolution-study] [--workspace-scan] [--master]

``--resolution-study`` reruns the culling at 1 cm and 0.25 cm (7.8 M designs, ~1 GB) to
check the thesis's remark that l1 shrinks at another resolution.  ``--workspace-scan``
culls the grid for 2,835 rectangular workspaces (x in [-hx, hx], y in [y0 - hy, y0 + hy],
y0 6-16 cm, hx 0-7 cm, hy 0-4 cm, 0.5 cm steps, 11 x 7 samples each) and lists those whose
optimum is nearest Table 3.1's (a few minutes).  ``--master`` times ``twin design optimize
--device master`` (``twin.design.master.optimise``).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core; must precede the numpy import

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from twin.design import culling, planar, table31, tight  # noqa: E402


def cm(d):
    return "(" + ", ".join(f"{100 * v:.1f}" for v in d.values()) + ")"


def bench_workspace(name, grid, exhaustive=True):
    W = table31.workspace(name)
    prob = planar.PlanarFiveBarProblem(grid, W)
    rows = []
    for bound in culling.BOUNDS:
        for order in culling.ORDERS:
            best = None
            for _ in range(3):  # best of three (the first call also warms caches)
                r = culling.cull(prob, bound=bound, order=order)
                best = r if best is None or r.seconds < best.seconds else best
            rows.append(dict(bound=bound, order=order, seconds=best.seconds,
                             evaluations=best.evaluations, iterations=best.iterations,
                             optimum=grid.as_dict(best.index), gii=best.gii))
    best = None
    for _ in range(3):
        t = tight.cull_tight(prob)
        best = t if best is None or t.seconds < best.seconds else best
    rows.append(dict(bound="tight", order="-", seconds=best.seconds,
                     evaluations=best.evaluations, iterations=best.iterations,
                     optimum=grid.as_dict(best.index), gii=best.gii,
                     box=best.box_evaluations, point=best.point_evaluations,
                     arm=best.arm_evaluations, survivors=best.survivors))
    out = dict(workspace=name, points=len(W), designs=grid.size, culling=rows)
    if exhaustive:
        ex = culling.exhaustive(prob)
        out["exhaustive"] = dict(seconds=ex.seconds, evaluations=ex.evaluations,
                                 optimum=grid.as_dict(ex.index), gii=ex.gii)
        for r in rows:
            r["equal"] = bool(grid.index_of(list(r["optimum"].values())) == ex.index)
            r["ratio"] = ex.evaluations / r["evaluations"]
        th = grid.index_of(table31.THESIS_OPTIMUM)
        out["thesis"] = dict(gii=float(ex.all_gii[th]),
                             rank=int(np.count_nonzero(ex.all_gii > ex.all_gii[th])) + 1)
    return out


def resolution_study():
    W = table31.path_workspace()
    out = []
    for step in (0.01, 0.005, 0.0025):
        g = planar.table_3_1_grid(step)
        t0 = time.perf_counter()
        r = culling.cull(planar.PlanarFiveBarProblem(g, W))
        out.append(dict(step=step, designs=g.size, optimum=g.as_dict(r.index), gii=r.gii,
                        evaluations=r.evaluations, seconds=time.perf_counter() - t0))
    return out


def workspace_scan(grid):
    thesis = np.array(table31.THESIS_OPTIMUM)
    rows = []
    for y0 in np.arange(0.06, 0.1601, 0.005):
        for hx in np.arange(0.0, 0.0701, 0.005):
            for hy in np.arange(0.0, 0.0401, 0.005):
                X, Y = np.meshgrid(np.linspace(-hx, hx, 11), np.linspace(y0 - hy, y0 + hy, 7))
                W = np.unique(np.round(np.stack([X.ravel(), Y.ravel()], -1), 12), axis=0)
                r = culling.cull(planar.PlanarFiveBarProblem(grid, W))
                v = grid.values(r.index)
                rows.append(dict(y0=float(y0), hx=float(hx), hy=float(hy),
                                 optimum=v.tolist(), gii=r.gii,
                                 distance=float(np.abs(v - thesis).sum())))
    rows.sort(key=lambda r: (r["distance"], -r["gii"]))
    return dict(count=len(rows), exact=[r for r in rows if r["distance"] < 1e-9],
                nearest=rows[:10])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the results as JSON")
    ap.add_argument("--no-exhaustive", action="store_true")
    ap.add_argument("--resolution-study", action="store_true")
    ap.add_argument("--workspace-scan", action="store_true")
    ap.add_argument("--master", action="store_true")
    a = ap.parse_args()
    grid = planar.table_3_1_grid()
    res = dict(machine=platform.platform(), python=platform.python_version(),
               numpy=np.__version__, workspaces=[])
    for name in table31.WORKSPACES:
        b = bench_workspace(name, grid, exhaustive=not a.no_exhaustive)
        res["workspaces"].append(b)
        print(f"W = {name} ({b['points']} points), {b['designs']} designs")
        for r in b["culling"]:
            extra = (f", equal {r['equal']}, ratio {r['ratio']:.1f}x" if "ratio" in r else "")
            print(f"  culling bound ({r['bound']}) {r['order']:9s}: {r['seconds']:7.3f} s, "
                  f"{r['evaluations']:>9d} evaluations, {r['iterations']:3d} iterations, "
                  f"optimum {cm(r['optimum'])} cm GII {r['gii']:.6f}{extra}")
            if r["bound"] == "tight":
                print(f"    tight: {r['box']} box + {r['point']} point evaluations, "
                      f"{r['arm']} arm tabulations, {r['survivors']} designs to the final "
                      f"culling")
        if "exhaustive" in b:
            e = b["exhaustive"]
            print(f"  exhaustive:                   {e['seconds']:7.3f} s, "
                  f"{e['evaluations']:>9d} evaluations, optimum {cm(e['optimum'])} cm "
                  f"GII {e['gii']:.6f}")
            print(f"  Table 3.1's (1.5, 7.5, 9, 9, 7.5) cm: GII {b['thesis']['gii']:.6f}, "
                  f"rank {b['thesis']['rank']}")
    if a.resolution_study:
        res["resolution_study"] = resolution_study()
        for r in res["resolution_study"]:
            print(f"resolution {100 * r['step']:.2f} cm ({r['designs']} designs): optimum "
                  f"{cm(r['optimum'])} cm, GII {r['gii']:.6f}, {r['seconds']:.2f} s")
    if a.workspace_scan:
        res["workspace_scan"] = workspace_scan(grid)
        sc = res["workspace_scan"]
        print(f"workspace scan: {len(sc['exact'])} of {sc['count']} rectangles give Table 3.1's "
              f"optimum; nearest:")
        for r in sc["nearest"][:5]:
            v = ", ".join(f"{100 * x:.1f}" for x in r["optimum"])
            print(f"  y0 {100 * r['y0']:.1f} hx {100 * r['hx']:.1f} hy {100 * r['hy']:.1f} cm: "
                  f"({v}) GII {r['gii']:.3f}")
    if a.master:
        from twin.design import master

        t0 = time.perf_counter()
        rep = master.optimise()
        wall = time.perf_counter() - t0
        res["master"] = dict(wall=wall, optimum=rep["optimum"], gii=rep["gii"],
                             prototype=rep["prototype"], evaluations=rep["evaluations"],
                             stages=rep["stages"])
        ev = rep["evaluations"]
        print(f"master: {wall:.1f} s (search {rep['seconds']:.1f} s), {ev['culling']} "
              f"evaluations vs {ev['exhaustive']} exhaustive "
              f"({ev['exhaustive'] / ev['culling']:.0f}x); GII {rep['gii']:.4f}, prototype "
              f"{rep['prototype']['gii']:.4f}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
