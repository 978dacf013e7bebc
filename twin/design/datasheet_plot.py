"""The datasheet figure (``twin design datasheet --out DIR`` -> ``DIR/datasheet.png``).

Three panels from the report of :func:`twin.design.datasheet.report` (nothing is computed
here): the guaranteed force (N) and torque (mN m) of the prototype beside the published
maxima of the reference devices, on linear axes from 0 with every bar labelled with its
value, and the prototype's resolution, isotropy (GII) and workspace as a table.

* Bar kinds, each in the legend: the prototype's *guaranteed continuous* (Table 4.2
  continuous torques), *guaranteed peak* (stall torques) and *through the drives* (the
  current the modelled drives reach, twin.hardware) values, and the references' *published
  maximum* (CHAI3D's device classes).  The prototype's torque has two rows: about the
  stylus axis (only the roll motor makes it) and perpendicular to it (the five-bars);
  the report gives the drives' value about the axis only.
* A row without a bar says why in place of the bar: the omega.6 renders no torque (CHAI3D
  specifies a maximum torque of 0: its rotations are sensed, not actuated), so its torque
  row reads "no torque: rotations sensed only" instead of being left empty.
* Linear axes: the torques span 1.3 to 366 mN m, so the bars about the stylus axis are
  slivers; their labels carry the values.  A log axis would need an arbitrary origin for
  the bars' lengths.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Bar kinds in legend order: (key, legend label, colour).
KINDS = (("continuous", "prototype: guaranteed continuous (Table 4.2 continuous torques)",
          "C1"),
         ("peak", "prototype: guaranteed peak (Table 4.2 stall torques)", "C3"),
         ("drives", "prototype: through the drives (twin.hardware D/A and amplifier)", "C2"),
         ("published", "reference device: published maximum (CHAI3D device class)", "C0"))
NO_TORQUE = "no torque: rotations sensed only"
MNM = 1000.0  # N m -> mN m (display)


def _value(v: float) -> str:
    return f"{v:.3g}"


def plot_data(report: dict) -> dict:
    """The figure's content: ``{"force": rows, "torque": rows, "facts": [(name, text)]}``
    where a row is ``{"label", "bars": [(kind, value)], "note"}`` (force N, torque mN m;
    ``note`` is set where a row has no bar)."""
    rows = report["rows"]
    f, m, dr = report["force"], report["torque"], report["through_drives"]
    force = [dict(label="this prototype", note=None,
                  bars=[("continuous", f["continuous"]), ("peak", f["peak"]),
                        ("drives", dr["force"])])]
    torque = [dict(label="this prototype,\nabout the stylus axis", note=None,
                   bars=[("continuous", MNM * m["continuous"]), ("peak", MNM * m["peak"]),
                         ("drives", MNM * dr["torque"])]),
              dict(label="this prototype,\nperpendicular to it", note=None,
                   bars=[("continuous", MNM * m["transverse_continuous"]),
                         ("peak", MNM * m["transverse_peak"])])]
    for r in rows[1:]:
        force.append(dict(label=r["device"], note=None, bars=[("published", r["force"])]))
        if r["torque"]:
            torque.append(dict(label=r["device"], note=None,
                               bars=[("published", MNM * r["torque"])]))
        else:  # CHAI3D: maximum torque 0 (None in the report), rotations not actuated
            torque.append(dict(label=r["device"], note=NO_TORQUE, bars=[]))
    res, iso, smp = report["resolution"], report["isotropy"], report["sample"]
    box = " x ".join(f"{1000 * v:.0f}" for v in smp["box_size"])
    counts = res["encoder_counts"]
    facts = [
        ("position resolution", f"{1000 * res['position']:.2f} mm worst, "
                                f"{1000 * res['position_at_home']:.2f} mm at home"),
        ("orientation resolution", f"{np.degrees(res['orientation']):.2f} deg worst"),
        ("encoders (counts/rev)", f"{counts[0]} (A1-A6), {counts[-1]} (A7)"),
        ("force GII", f"{iso['force_gii']:.3f} (normalised, (2.6)); "
                      f"{iso['force_gii_unnormalised']:.3f} raw"),
        ("torque GII", f"{iso['torque_gii']:.3f}"),
        ("workspace", f"dexterous box {box} mm"),
        ("orientations", f"home and +-{smp['tilt_deg']:g} deg about x and z"),
        ("sample", f"{smp['poses']} poses ({smp['per_axis']} per box axis)"),
        ("binding motors", f"force {f['binding_motor']}, torque {m['binding_motor']}"),
    ]
    return {"force": force, "torque": torque, "facts": facts}


def _bars(ax, rows, unit: str) -> None:
    colour = {k: c for k, _, c in KINDS}
    height = 0.8
    y_labels = []
    top = max((v for r in rows for _, v in r["bars"]), default=1.0)
    for i, r in enumerate(rows):
        y_labels.append(r["label"])
        n = max(len(r["bars"]), 1)
        h = height / n
        for j, (kind, v) in enumerate(r["bars"]):
            y = i - height / 2 + (j + 0.5) * h
            ax.barh(y, v, height=0.9 * h, color=colour[kind], gid=kind)
            ax.text(v + 0.01 * top, y, _value(v), va="center", ha="left", fontsize=7)
        if r["note"]:
            ax.text(0.01 * top, i, r["note"], va="center", ha="left", fontsize=7,
                    style="italic", color="0.3")
    ax.set_yticks(np.arange(len(rows)), y_labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xscale("linear")
    ax.set_xlim(0.0, 1.18 * top)  # room for the value labels
    ax.set_xlabel(unit, fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(True, axis="x", lw=0.3, color="0.85")
    ax.set_axisbelow(True)


def figure(report: dict):
    """The datasheet figure (a matplotlib ``Figure`` on an Agg canvas, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    data = plot_data(report)
    fig = Figure(figsize=(12.5, 7.0), dpi=110)
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(2, 2, height_ratios=(1.0, 0.42), wspace=0.62, hspace=0.45,
                          left=0.15, right=0.98, top=0.9, bottom=0.03)
    ax_f = fig.add_subplot(gs[0, 0])
    _bars(ax_f, data["force"], "guaranteed / maximum force (N)")
    ax_f.set_title("force", fontsize=9)
    ax_t = fig.add_subplot(gs[0, 1])
    _bars(ax_t, data["torque"], "guaranteed / maximum torque (mN m)")
    ax_t.set_title("torque", fontsize=9)
    ax_x = fig.add_subplot(gs[1, :])
    ax_x.axis("off")
    facts = data["facts"]
    half = -(-len(facts) // 2)
    cells = [[*facts[i], *(facts[i + half] if i + half < len(facts) else ("", ""))]
             for i in range(half)]
    table = ax_x.table(cellText=cells, cellLoc="left", colWidths=(0.14, 0.36, 0.14, 0.36),
                       loc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(7.5)
    table.scale(1.0, 1.35)
    ax_x.set_title("this prototype: resolution, isotropy (GII), workspace", fontsize=9)
    handles = [Patch(color=c, label=label) for _, label, c in KINDS]
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.55, 0.355), ncol=2,
               fontsize=7.5, frameon=False)
    fig.suptitle("Guaranteed in every direction over the dexterous box (this prototype, "
                 "computed) vs published maxima (reference devices)", fontsize=9.5)
    return fig


def save(report: dict, out) -> list[str]:
    """Write ``out/datasheet.png``; returns its path in a list (as the other plots do)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "datasheet.png"
    figure(report).savefig(path)
    return [str(path)]
