"""Interactive figures of a run (plotly), laid out like the thesis' Chapter 6 figures.

Each builder returns a ``plotly.graph_objects.Figure``; ``twin.report.html`` embeds them with
plotly.js inlined once.  Series are drawn at the log's rate, or every ``k``-th sample when
a trace would exceed ``MAX_POINTS`` (a 30 s run at 1 kHz: every 2nd, 2 ms apart), as
float32 (the page holds them as base64 typed arrays, not 17-digit decimals).  Display units
are mm, deg, N, N m, A (converted here from the log's SI).

This module: the common helpers and the free-motion figures (thesis Figures 6.2-6.13).
"""

from __future__ import annotations

import math

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

#: Largest number of points of one trace (see the module docstring).
MAX_POINTS = 15000
#: One colour per run of an overlay (plotly's default qualitative palette).
RUN_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
#: The seven motor currents and the three axes.
MOTOR_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
#: The free-motion figures: (arrays key index, label, unit, thesis figures with sigmoid
#: smoothing, without).  Orientation angles as in the thesis: yaw about x (psi), pitch
#: about y (theta), roll about z (phi); ``matrix_to_rpy`` gives (roll, pitch, yaw).
POSITION_AXES = ((0, "x-coordinate", "6.2", "6.8"), (1, "y-coordinate", "6.3", "6.9"),
                 (2, "z-coordinate", "6.4", "6.10"))
ANGLE_AXES = ((2, "Yaw about x-axis, psi", "6.5", "6.11"),
              (1, "Pitch about y-axis, theta", "6.6", "6.12"),
              (0, "Roll about z-axis, phi", "6.7", "6.13"))


def trace(t, y, name, *, colour=None, dash=None, group=None, show=True, width=1.5):
    """A line trace of ``y`` over ``t`` (s), decimated to at most MAX_POINTS, float32."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    k = max(1, math.ceil(len(t) / MAX_POINTS))
    t, y = t[::k], y[::k].astype(np.float32)
    kw = {}
    d = np.diff(t)
    if len(d) and np.allclose(d, d[0], rtol=0, atol=1e-9):
        kw.update(x0=float(t[0]), dx=float(d[0]))  # a uniform time axis: no x array
    else:
        kw["x"] = t.astype(np.float32)
    return go.Scatter(y=y, name=name, mode="lines", legendgroup=group, showlegend=show,
                      line={"color": colour, "dash": dash, "width": width}, **kw)


def layout(fig: go.Figure, title: str, height: int = 420) -> go.Figure:
    fig.update_layout(title={"text": title, "x": 0.01, "font": {"size": 15}}, height=height,
                      template="plotly_white", margin={"l": 70, "r": 20, "t": 60, "b": 45},
                      legend={"orientation": "h", "y": -0.14, "font": {"size": 11}},
                      hovermode="x unified")
    return fig


def note(fig: go.Figure, text: str, y: float = 1.0) -> None:
    """A boxed annotation at the figure's top right (paper coordinates)."""
    fig.add_annotation(text=text, xref="paper", yref="paper", x=1.0, y=y, xanchor="right",
                       yanchor="top", showarrow=False, align="left", font={"size": 11},
                       bgcolor="rgba(255,255,255,0.85)", bordercolor="#888", borderwidth=1)


def shade(fig: go.Figure, spans, label: str = "", colour: str = "#888", row=None, col=None):
    """Grey bands over the time spans [(a, b), ...] (s); ``label`` on the first."""
    for k, (a, b) in enumerate(spans):
        kw = {} if row is None else {"row": row, "col": col}
        fig.add_vrect(x0=a, x1=b, fillcolor=colour, opacity=0.12, line_width=0,
                      annotation_text=label if k == 0 and label else None,
                      annotation_position="top left", annotation_font_size=10, **kw)


def _run_traces(fig, runs, key, col, scale, with_ref):
    """Per run: master (cmd), PD reference (ref) and slave (act) in row 1; the smoothing's
    part (ref - cmd) and the controller's (act - ref) of the error in row 2."""
    for n, (label, a) in enumerate(runs):
        c = RUN_COLOURS[n % len(RUN_COLOURS)]
        t = a["t"]
        cmd, act = a[f"{key}_cmd"][:, col] * scale, a[f"{key}_act"][:, col] * scale
        ref = a[f"{key}_ref"][:, col] * scale if with_ref and f"{key}_ref" in a else None
        tag = f" [{label}]" if label else ""
        fig.add_trace(trace(t, cmd, f"master (pose_cmd){tag}", colour=c, width=1.2,
                            group=f"cmd{n}"), row=1, col=1)
        if ref is not None:
            fig.add_trace(trace(t, ref, f"PD reference (pose_ref){tag}", colour=c, dash="dot",
                                group=f"ref{n}"), row=1, col=1)
        fig.add_trace(trace(t, act, f"slave (pose){tag}", colour=c, dash="dash", width=2,
                            group=f"act{n}"), row=1, col=1)
        if ref is not None:
            fig.add_trace(trace(t, ref - cmd, f"smoothing: ref - cmd{tag}", colour=c,
                                dash="dot", group=f"ref{n}", show=False), row=2, col=1)
            fig.add_trace(trace(t, act - ref, f"controller: pose - ref{tag}", colour=c,
                                group=f"act{n}", show=False), row=2, col=1)
        else:
            fig.add_trace(trace(t, act - cmd, f"pose - cmd{tag}", colour=c,
                                group=f"act{n}", show=False), row=2, col=1)


def _axis_figure(runs, key, col, title, unit, scale, figs):
    with_ref = all(f"{key}_ref" in a for _, a in runs)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, row_heights=[0.68, 0.32],
                        vertical_spacing=0.06)
    _run_traces(fig, runs, key, col, scale, with_ref)
    fig.update_yaxes(title_text=f"{unit}", row=1, col=1)
    fig.update_yaxes(title_text=f"error ({unit})", row=2, col=1)
    fig.update_xaxes(title_text="t (s)", row=2, col=1)
    cap = (f"thesis Fig. {figs[0]} (sigmoid smoothing) / Fig. {figs[1]} (no smoothing)")
    layout(fig, f"Master and slave {title} - {cap}", height=470)
    if with_ref:
        note(fig, "lower panel: dotted = smoothing's lag (pose_ref - pose_cmd),<br>"
                  "solid = controller's (pose - pose_ref)", y=0.30)
    return fig


def free_motion(runs) -> list[tuple[str, go.Figure]]:
    """The six figures of Figures 6.2-6.7 / 6.8-6.13: x, y, z (mm, in the slave base {0})
    and yaw, pitch, roll (deg), master mapped into {0} (``/slave/pose_cmd``) against the
    slave; every run of ``runs`` ([(label, tracking arrays), ...]) overlaid."""
    out = []
    for col, title, f1, f2 in POSITION_AXES:
        out.append((f"{title} (thesis Figs. {f1}, {f2})",
                    _axis_figure(runs, "p", col, title, f"{'xyz'[col]} (mm)", 1e3, (f1, f2))))
    for col, title, f1, f2 in ANGLE_AXES:
        out.append((f"{title} (thesis Figs. {f1}, {f2})",
                    _axis_figure(runs, "rpy", col, title, "angle (deg)", 1.0, (f1, f2))))
    return out


def closure(t, v) -> go.Figure:
    fig = go.Figure(trace(t, np.maximum(v, 1e-16), "violation_max"))
    fig.update_yaxes(type="log", title_text="violation (m)")
    fig.update_xaxes(title_text="t (s)")
    return layout(fig, "Loop-closure violation of the master model (/closure)", height=300)
