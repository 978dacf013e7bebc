"""PNG figures of the design tools (matplotlib's Agg canvas; no pyplot, no global state).

Every function takes a report dict of the matching command and a directory, writes its
PNGs there and returns their paths.  Axes show cm and N cm / N (the thesis's units for the
five-bar studies) or mm; the data stay SI.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

CM = 100.0


def _figure(w=6.4, h=4.8):
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, out: Path, name: str) -> str:
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    fig.tight_layout()
    fig.savefig(path)
    return str(path)


def _linkage(ax, lengths, x, y, **kw):
    """Draw the five-bar (planar convention) with its end point at (x, y) (m, shown in cm)."""
    from . import planar

    (o2x, o2y), (o4x, o4y) = planar.elbows(*lengths, x, y)
    l1 = lengths[0]
    xs = np.array([l1, o2x, x, o4x, -l1]) * CM
    ys = np.array([0.0, o2y, y, o4y, 0.0]) * CM
    ax.plot(xs, ys, marker="o", ms=3, **kw)


def optimize(report: dict, out) -> list[str]:
    """Culling history, the GII landscape (when the exhaustive search ran) and the optimum."""
    out = Path(out)
    paths = []
    hist = report["history"]
    fig = _figure()
    ax = fig.add_subplot()
    it = np.arange(1, len(hist) + 1)
    ax.semilogy(it, [max(h["survivors"], 0.5) for h in hist], "o-", label="survivors")
    ax.set_xlabel("iteration (candidate fully evaluated)")
    ax.set_ylabel("surviving designs")
    ax2 = ax.twinx()
    ax2.plot(it, [h["gii"] for h in hist], "s--", color="C1", label="candidate GII")
    ax2.plot(it, [h["incumbent_gii"] for h in hist], "-", color="C2", label="incumbent GII")
    ax2.set_ylabel("GII")
    ax.set_title(f"GII culling: {report['evaluations']['culling']} evaluations, "
                 f"{report['grid']['size']} designs")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="center right", fontsize=8)
    paths.append(_save(fig, out, "culling_history.png"))

    all_gii = report.get("_all_gii")
    opt = report["optimum"]
    if all_gii is not None:
        shape = report["grid"]["shape"]
        g = np.asarray(all_gii).reshape(shape)
        mins, steps = report["grid"]["min"], []
        for k, n in enumerate(shape):
            steps.append((report["grid"]["max"][k] - mins[k]) / max(n - 1, 1))
        idx = [int(round((opt[nm] - mins[k]) / steps[k])) if steps[k] else 0
               for k, nm in enumerate(("l1", "l2", "l3", "l4", "l5"))]
        # symmetric slice through the optimum: l5 = l2 (rows), l4 = l3 (columns), l1 fixed
        n2, n3 = min(shape[1], shape[4]), min(shape[2], shape[3])
        a, b = np.arange(n2)[:, None], np.arange(n3)[None, :]
        sl = g[idx[0], a, b, b, a]
        fig = _figure()
        ax = fig.add_subplot()
        ext = [(mins[2] - steps[2] / 2) * CM, (report["grid"]["max"][2] + steps[2] / 2) * CM,
               (mins[1] - steps[1] / 2) * CM, (report["grid"]["max"][1] + steps[1] / 2) * CM]
        im = ax.imshow(sl, origin="lower", extent=ext, aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label="GII")
        ax.plot(opt["l3"] * CM, opt["l2"] * CM, "r*", ms=12, label="optimum")
        th = report["thesis"]["optimum"]
        if abs(th["l1"] - opt["l1"]) < 1e-12:
            ax.plot(th["l3"] * CM, th["l2"] * CM, "wx", ms=9, label="Table 3.1")
        ax.set_xlabel("l3 = l4 (cm)")
        ax.set_ylabel("l2 = l5 (cm)")
        ax.set_title(f"GII, symmetric designs, l1 = {opt['l1'] * CM:.1f} cm")
        ax.legend(fontsize=8)
        paths.append(_save(fig, out, "gii_landscape.png"))

    W = np.asarray(report["workspace"])
    L = [opt[k] for k in ("l1", "l2", "l3", "l4", "l5")]
    th = report["thesis"]["optimum"]
    Lt = [th[k] for k in ("l1", "l2", "l3", "l4", "l5")]
    fig = _figure(12, 4.2)
    picks = (("left end", W[np.argmin(W[:, 0])]), ("centre", W[len(W) // 2]),
             ("right end", W[np.argmax(W[:, 0])]))
    for k, (where, p) in enumerate(picks):
        ax = fig.add_subplot(1, 3, k + 1)
        ax.plot(W[:, 0] * CM, W[:, 1] * CM, ".", color="0.6", ms=3, label="workspace W")
        _linkage(ax, L, p[0], p[1], color="C0", label=f"optimum, GII {report['gii']:.4f}")
        _linkage(ax, Lt, p[0], p[1], color="C3", ls="--",
                 label=f"Table 3.1, GII {report['thesis']['gii']:.4f}")
        ax.set_aspect("equal")
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        ax.set_title(f"end point at the {where} of W", fontsize=9)
        if k == 0:
            ax.legend(fontsize=7)
    paths.append(_save(fig, out, "optimum_linkage.png"))
    return paths


def ellipses(report: dict, out) -> list[str]:
    """Figures 2.2 (ellipses at x = 0, +-5 cm), 2.3 (all ellipses and the GII circles) and
    the condition number against the GII along the path."""
    from .ellipses import ellipse_points

    out = Path(out)
    paths = []
    fig = _figure()
    ax = fig.add_subplot()
    for k, e in enumerate(report["figure_2_2"]):
        if not e["reachable"]:
            continue
        P = ellipse_points(np.asarray(e["G"])) * CM
        ax.plot(P[:, 0], P[:, 1], color=f"C{k}", label=f"x = {e['x'] * CM:+.0f} cm, "
                                                       f"K = {e['condition']:.2f}")
    missing = [e["x"] for e in report["figure_2_2"] if not e["reachable"]]
    ax.set_aspect("equal")
    ax.set_xlabel("tau2 (N cm per N)")
    ax.set_ylabel("tau3 (N cm per N)")
    title = f"torque ellipses, y = {report['y'] * CM:.0f} cm ({report['reading']})"
    if missing:
        title += "; unreachable x = " + ", ".join(f"{x * CM:+.0f}" for x in missing)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out, "figure_2_2.png"))

    path = report["path"]
    x = np.asarray(path["x"])
    from . import planar

    L = [report["lengths"][k] for k in ("l1", "l2", "l3", "l4", "l5")]
    G = planar.torque_matrix(*L, x, report["y"])
    fig = _figure()
    ax = fig.add_subplot()
    for Gi in G[:: max(1, len(G) // 20)]:
        P = ellipse_points(Gi) * CM
        ax.plot(P[:, 0], P[:, 1], color="C0", lw=0.6)
    ax.add_patch(Circle((0, 0), report["inscribed_radius"] * CM, fill=False, color="C3", lw=2,
                        label=f"inscribed, r = {report['inscribed_radius'] * CM:.2f}"))
    rc = report["circumscribed_radius"] * CM
    ax.add_patch(Circle((0, 0), rc, fill=False, color="C2", lw=2,
                        label=f"circumscribed, r = {rc:.2f}"))
    r = report["circumscribed_radius"] * CM * 1.05
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel("tau2 (N cm per N)")
    ax.set_ylabel("tau3 (N cm per N)")
    ax.set_title(f"all torque ellipses on |x| <= {report['x_max'] * CM:.0f} cm: "
                 f"GII = {report['gii']:.3f}", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    paths.append(_save(fig, out, "figure_2_3.png"))

    fig = _figure()
    ax = fig.add_subplot()
    K = np.asarray(path["condition"])
    ax.plot(x * CM, 1.0 / K, label="1/K (local, (2.1))")
    ax.axhline(report["gii"], color="C3", label=f"GII (global, (2.2)) = {report['gii']:.3f}")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("isotropy")
    ax.set_ylim(0, 1.05)
    ax2 = ax.twinx()
    ax2.plot(x * CM, K, color="C1", ls="--", label="K")
    ax2.set_ylabel("condition number K")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower center", fontsize=8)
    ax.set_title("local condition number against the global isotropy index", fontsize=9)
    paths.append(_save(fig, out, "condition_vs_gii.png"))
    return paths


def workspace(report: dict, out) -> list[str]:
    """Sections of the voxel workspace through the home position with the dexterous box and
    the largest boxes, and the planar region of one five-bar."""
    out = Path(out)
    paths = []
    vox = report["_voxels"]
    ax_x, ax_y, ax_z = (a * 1000 for a in vox.axes)
    c = np.asarray(report["dexterous_box"]["center"]) * 1000
    size = np.asarray(report["dexterous_box"]["size"]) * 1000
    big = np.asarray(report["largest_box"]["size"]) * 1000
    bigt = np.asarray(report["largest_box_tilted"]["size"]) * 1000
    ix = int(np.argmin(np.abs(ax_x - c[0])))
    iy = int(np.argmin(np.abs(ax_y - c[1])))
    iz = int(np.argmin(np.abs(ax_z - c[2])))
    fig = _figure(12, 4.2)
    views = [("x (mm)", "z (mm)", vox.mask[:, iy, :], ax_x, ax_z, (0, 2), f"y = {ax_y[iy]:.0f}"),
             ("y (mm)", "z (mm)", vox.mask[ix, :, :], ax_y, ax_z, (1, 2), f"x = {ax_x[ix]:.0f}"),
             ("x (mm)", "y (mm)", vox.mask[:, :, iz], ax_x, ax_y, (0, 1), f"z = {ax_z[iz]:.0f}")]
    for k, (xl, yl, M, a, b, (i, j), where) in enumerate(views):
        ax = fig.add_subplot(1, 3, k + 1)
        ax.pcolormesh(a, b, M.T, cmap="Blues", vmin=0, vmax=1.6, shading="nearest")
        for s, col, lab in ((size, "C3", "Table 4.2 box"), (big, "C2", "largest (home)"),
                            (bigt, "C1", "largest (+-30 deg)")):
            ax.add_patch(Rectangle((c[i] - s[i] / 2, c[j] - s[j] / 2), s[i], s[j], fill=False,
                                   color=col, lw=1.5, label=lab))
        ia, ib = np.nonzero(M)
        if ia.size:
            pad = 3 * vox.step * 1000
            ax.set_xlim(a[ia.min()] - pad, a[ia.max()] + pad)
            ax.set_ylim(b[ib.min()] - pad, b[ib.max()] + pad)
        ax.set_aspect("equal")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(f"section {where} mm", fontsize=9)
        if k == 0:
            ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"workspace at the home orientation: {report['volume'] * 1e3:.1f} L "
                 f"(margin {report['constraints']['margin']})", fontsize=10)
    paths.append(_save(fig, out, "workspace_sections.png"))

    xs, rs, mask = report["_planar"]
    fig = _figure()
    ax = fig.add_subplot()
    ax.pcolormesh(xs * 1000, rs * 1000, mask.T, cmap="Blues", vmin=0, vmax=1.6,
                  shading="nearest")
    hx, hz = size[0] / 2, size[2] / 2
    ax.add_patch(Rectangle((-hx, c[2] - hz), 2 * hx, 2 * hz, fill=False, color="C3",
                           label="dexterous box (y = 0 section)"))
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("rho: distance from the waist axis (mm)")
    ax.set_title("one five-bar's feasible plane region (revolved by the waist)", fontsize=9)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out, "workspace_planar.png"))
    return paths


def datasheet(report: dict, out) -> list[str]:
    """Force and torque of the prototype beside the reference devices, with its resolution,
    GII and workspace (:mod:`twin.design.datasheet_plot`)."""
    from .datasheet_plot import save

    return save(report, out)
