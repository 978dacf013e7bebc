"""Force figures: the force-feedback pushes (thesis Figures 6.15-6.20), the signed current
pattern, the F/T reading over a run, and the contact with its penetration in view.

The F/T samples before the tare (``twin.report.tare``) are not drawn: their span is shaded
and labelled instead.
"""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .figures import AXIS_COLOURS, MOTOR_COLOURS, layout, note, shade, trace

#: Thesis figure numbers of each push's (sensed force, motor currents) pair.
PUSH_FIGURES = (("6.15", "6.16"), ("6.17", "6.18"), ("6.19", "6.20"))
#: s shown before and after each push's ramps.
MARGIN = 0.5
UNTARED = "F/T not tared yet: not drawn, left out of every metric"


def _untared(fig, t0, tare_t, **kw):
    if tare_t is not None and tare_t > t0:
        shade(fig, [(t0, tare_t)], UNTARED, colour="#a60", **kw)


def _mapping_text(amap) -> str:
    if not amap:
        return ""
    return "sensor to master: " + ", ".join(amap["text"])


def wrench(ft, title, tare_t=None, windows=(), t_range=None, amap=None) -> go.Figure:
    """Force (N) and torque (N m) in two panels, the hold windows shaded."""
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.07)
    t = ft["t"]
    sel = np.ones(len(t), bool) if t_range is None else (t >= t_range[0]) & (t <= t_range[1])
    for r, (key, sym) in enumerate((("force", "F"), ("torque", "T")), start=1):
        for i, ax in enumerate("xyz"):
            fig.add_trace(trace(t[sel], ft[key][sel, i], f"{sym}{ax}",
                                colour=AXIS_COLOURS[i], dash=None if r == 1 else "dash"),
                          row=r, col=1)
    fig.update_yaxes(title_text="force (N)", row=1, col=1)
    fig.update_yaxes(title_text="torque (N m)", row=2, col=1)
    fig.update_xaxes(title_text="t (s)", row=2, col=1)
    shade(fig, windows, "hold")
    if t_range is None:
        _untared(fig, 0.0, tare_t)
    layout(fig, title, height=430)
    if amap:
        note(fig, _mapping_text(amap))
    return fig


def currents(mot, title, windows=(), t_range=None, text="") -> go.Figure:
    t = mot["t"]
    sel = np.ones(len(t), bool) if t_range is None else (t >= t_range[0]) & (t <= t_range[1])
    fig = go.Figure([trace(t[sel], mot["current"][sel, i], f"A{i + 1}", colour=MOTOR_COLOURS[i])
                     for i in range(mot["current"].shape[1])])
    fig.update_yaxes(title_text="current (A)")
    fig.update_xaxes(title_text="t (s)")
    shade(fig, windows, "hold")
    layout(fig, title, height=380)
    if text:
        note(fig, text)
    return fig


def push_pairs(ft, mot, ff, ramp) -> list[tuple[str, go.Figure]]:
    """Per push: its sensed force (Figures 6.15/6.17/6.19) and the seven currents
    (6.16/6.18/6.20), over the push's ramps and hold plus MARGIN."""
    out = []
    amap = ff.get("sensor_to_master")
    for p, (ff_fig, cur_fig) in zip(ff["pushes"], PUSH_FIGURES, strict=False):
        if not p["samples"]:  # a push the (short) log does not reach: no empty figure
            continue
        a, b = p["hold_s"]
        span = (a - ramp - MARGIN, b + ramp + MARGIN)
        ax, sensor = p["master_axis"], p.get("sensor_axis", "?")
        head = f"Push {p['push']}: force along master {ax}, read as {sensor} by the sensor"
        mapping = _mapping_text(amap)
        if ft is not None:
            out.append((f"Push {p['push']}: sensed force (thesis Fig. {ff_fig})",
                        wrench(ft, f"{head} - thesis Fig. {ff_fig} (F/T sensor frame)",
                               windows=[(a, b)], t_range=span, amap=amap)))
        text = (f"{mapping}<br>expected: {', '.join(p['loaded'])} loaded and equal; "
                f"{', '.join(p['near_zero'])} near zero")
        out.append((f"Push {p['push']}: motor currents (thesis Fig. {cur_fig})",
                    currents(mot, f"Push {p['push']} (master {ax}): motor currents A1..A7 - "
                                  f"thesis Fig. {cur_fig}", [(a, b)], span, text)))
    return out


def current_bars(ff) -> go.Figure:
    """Signed mean current of each motor over each push's hold (mA), one bar per push."""
    fig = go.Figure()
    names = [f"A{i + 1}" for i in range(7)]
    for k, p in enumerate(ff["pushes"]):
        if not p.get("mean_current_A"):
            continue
        y = [1e3 * (p["mean_current_A"][n] or 0.0) for n in names]
        fig.add_trace(go.Bar(x=names, y=y, name=f"push {p['push']}: master {p['master_axis']} "
                                                 f"({p.get('sensor_axis', '?')})",
                             marker_color=("#1f77b4", "#ff7f0e", "#2ca02c")[k % 3],
                             text=[f"{v:.1f}" for v in y], textposition="outside",
                             textfont={"size": 10}))
    fig.update_yaxes(title_text="mean current over the hold (mA), signed", zeroline=True,
                     zerolinecolor="#444")
    fig.update_xaxes(title_text="motor")
    layout(fig, "Motor currents per push (A1..A7 x push, signed; thesis §6.2 pattern)",
           height=420)
    fig.update_layout(barmode="group", hovermode="closest")
    return fig


def contact(pose, cmd, ref, c, ft, wc, tare_t) -> list[tuple[str, go.Figure]]:
    """Tool height above the table (mm) over the whole approach, then over the contact
    with the axis scaled to the penetration (um); the sensed and rendered forces."""
    h = c["table_height_m"]
    fig = make_subplots(rows=1, cols=2, column_widths=[0.4, 0.6], horizontal_spacing=0.09,
                        subplot_titles=("approach (mm above the table top)",
                                        "contact, scaled to the penetration (um)"))
    pen = max(c["penetration_m"], 1e-6)
    t = pose["t"]
    series = [("slave (pose)", pose, None, 2.0), ("PD reference (pose_ref)", ref, "dot", 1.5),
              ("master (pose_cmd)", cmd, "dash", 1.2)]
    for n, (name, s, dash, w) in enumerate(series):
        if s is None:
            continue
        z = s["pose.position"][:, 2] - h
        colour = ("#1f77b4", "#2ca02c", "#7f7f7f")[n]
        fig.add_trace(trace(s["t"], z * 1e3, name, colour=colour, dash=dash, width=w,
                            group=name), row=1, col=1)
        fig.add_trace(trace(s["t"], z * 1e6, name, colour=colour, dash=dash, width=w,
                            group=name, show=False), row=1, col=2)
    for col in (1, 2):
        fig.add_hline(y=0, line_color="#000", line_width=1, row=1, col=col)
    inside = np.flatnonzero(pose["pose.position"][:, 2] < h)
    if len(inside):
        a, b = t[inside[0]], t[inside[-1]]
        pad = 0.1 * (b - a) + 0.05
        fig.update_xaxes(range=[a - pad, b + pad], row=1, col=2)
    fig.update_yaxes(range=[-1.6 * pen * 1e6, 0.8 * pen * 1e6], row=1, col=2,
                     title_text="z - table top (um)")
    fig.update_yaxes(title_text="z - table top (mm)", row=1, col=1)
    fig.update_xaxes(title_text="t (s)")
    layout(fig, f"Contact: tool z against the table top (penetration "
                f"{c['penetration_m'] * 1e3:.2f} mm)", height=430)
    if c.get("commanded_depth_m"):
        note(fig, f"the master commands {c['commanded_depth_m'] * 1e3:.2f} mm below the top "
                  f"(off the right panel's scale);<br>the slave's PD stops "
                  f"{c['penetration_m'] * 1e3:.2f} mm in", y=0.93)
    out = [("Contact: penetration", fig)]
    if ft is not None and wc is not None:
        from .metrics import _align

        i, j = _align(ft, wc)
        tf = ft["t"][i]
        fs = np.linalg.norm(ft["force"][i], axis=1)
        fr = np.linalg.norm(wc["force"][j], axis=1)
        scale = c.get("force_scale") or 1.0
        f2 = go.Figure([trace(tf, fs, "|sensed F| (/slave/wrench)", colour="#1f77b4"),
                        trace(tf, fr / scale, f"|rendered F| / force_scale {scale:g} "
                                              "(/master/wrench_cmd)", colour="#d62728",
                              dash="dash")])
        f2.add_hline(y=c.get("contact_threshold_N", 0), line_dash="dot", line_color="#888",
                     annotation_text="contact threshold", annotation_font_size=10)
        _untared(f2, 0.0, tare_t)
        f2.update_yaxes(title_text="force (N)")
        f2.update_xaxes(title_text="t (s)")
        out.append(("Contact: sensed and rendered force",
                    layout(f2, "Contact: sensed force and rendered force (rescaled)", 380)))
    return out
