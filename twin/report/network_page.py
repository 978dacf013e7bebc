"""The network section of the page (issue 11): energy, transparency, tracking, the table.

Figures are drawn from ``twin.report.network.arrays`` (slave units, base frame {0});
display units are mJ, mm, ms, N and kN/m.
"""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from . import tables
from .figures import AXIS_COLOURS, layout, note, trace
from .network import CONTACT_FORCE_N
from .tables import DASH, num

SIDES = ("master", "slave")
#: Display of the study's oscillation amplitudes (another key: as it is, 4 digits).
OSCILLATION = {"force_N": ("slave force", 1, 3, "N"),
               "master_position_m": ("master position", 1e3, 4, "mm"),
               "master_speed_m_s": ("master speed", 1e3, 2, "mm/s")}


def _passive_text(m: dict) -> str:
    tol = m["passive_tol_J"]
    verdict = "passive" if m["passive"] else "NOT passive"
    return (f"{verdict}: min E = {num(m['energy_min_J'], 1e3, 3, 'mJ')} "
            f"(tolerance -{tol * 1e3:g} mJ)")


def energy(a: dict, m: dict) -> go.Figure:
    """The passivity observer E(t) with its tolerance, the two port energies and what the
    passivity controllers dissipated (mJ)."""
    t = a["t"]
    fig = go.Figure([
        trace(t, a["E"] * 1e3, "E = int P_m - int P_s (observer)", colour="#000", width=2.2),
        trace(t, a["int_Pm"] * 1e3, "int P_m dt (into the network, master port)",
              colour="#1f77b4", dash="dash"),
        trace(t, a["int_Ps"] * 1e3, "int P_s dt (out of the network, slave port)",
              colour="#d62728", dash="dash")])
    for i, side in enumerate(SIDES):
        fig.add_trace(trace(t, a["dissipated"][:, i] * 1e3,
                            f"dissipated by the {side} passivity controller",
                            colour=("#2ca02c", "#9467bd")[i], dash="dot"))
    fig.add_hline(y=-m["passive_tol_J"] * 1e3, line_dash="dot", line_color="#c00",
                  annotation_text=f"-tolerance ({m['passive_tol_J'] * 1e3:g} mJ)",
                  annotation_font_size=10)
    fig.add_hline(y=0, line_color="#888", line_width=1)
    fig.update_yaxes(title_text="energy (mJ)")
    fig.update_xaxes(title_text="t (s)")
    return layout(fig, f"Network energy: {_passive_text(m)}", height=430)


def _fit_line(fit, colour, name):
    a, b = fit["pen_range_m"]
    x = np.array([a, b])
    y = fit["k_N_m"] * x + fit["c_N"]
    return go.Scatter(x=(x * 1e3).astype(np.float32), y=y.astype(np.float32), mode="lines",
                      name=f"{name}: {fit['k_N_m'] / 1e3:.1f} kN/m",
                      line={"color": colour, "width": 2.5})


def transparency(a: dict, m: dict) -> go.Figure | None:
    """Force on +z0 against penetration below the table top: the force displayed at the
    master against the mapped master's penetration, the sensed force against the slave's,
    over the contact (``twin.report.network.contact_windows``), each with the line of its
    measured stiffness."""
    fm, fs = m.get("fit_perceived"), m.get("fit_environment")
    if not fm and not fs:
        return None
    fig = go.Figure()
    for fit, pen, f, window, colour, name, fitname in (
            (fm, a["pen_master"], a["f_displayed_z"], a["contact_master"], "#d62728",
             "displayed (-master_wrench z) vs master penetration", "perceived"),
            (fs, a["pen_slave"], a["f_sensed_z"], a["contact_slave"], "#1f77b4",
             "sensed (-slave_wrench z) vs slave penetration", "environment")):
        if not fit:
            continue
        sel = np.isfinite(pen) & np.isfinite(f) & window
        fig.add_trace(go.Scatter(x=(pen[sel] * 1e3).astype(np.float32),
                                 y=f[sel].astype(np.float32), mode="lines", name=name,
                                 line={"color": colour, "width": 1.2}, opacity=0.6))
        fig.add_trace(_fit_line(fit, colour, f"fitted {fitname} stiffness"))
    ratio = m.get("transparency")
    title = (f"Transparency {num(ratio, digits=3)} = perceived "
             f"{num(m.get('stiffness_perceived_N_m'), 1e-3, 1, 'kN/m')} / environment "
             f"{num(m.get('stiffness_environment_N_m'), 1e-3, 1, 'kN/m')} (loading); held "
             f"{num(m.get('transparency_held'), digits=3)}")
    fig.update_xaxes(title_text="penetration below the table top (mm)")
    fig.update_yaxes(title_text="force along +z0 (N)")
    layout(fig, title, height=430)
    fig.update_layout(hovermode="closest")
    note(fig, f"over the contact (sensed force above {CONTACT_FORCE_N:g} N; at the master "
              "one way later);<br>lines: the measured stiffness through the loading samples")
    return fig


def tracking(a: dict) -> go.Figure | None:
    """The slave tool against the mapped master per axis (mm) and the age of the packet in
    use at each side (ms)."""
    if "p_master" not in a:
        return None
    t = a["t"]
    fig = make_subplots(rows=4, cols=1, shared_xaxes=True, vertical_spacing=0.04,
                        row_heights=[0.24, 0.24, 0.24, 0.28])
    for i, ax in enumerate("xyz"):
        c = AXIS_COLOURS[i]
        fig.add_trace(trace(t, a["p_master"][:, i] * 1e3, f"master mapped into {{0}}, {ax}",
                            colour=c, dash="dash"), row=i + 1, col=1)
        fig.add_trace(trace(t, a["p_slave"][:, i] * 1e3, f"slave tool (/slave/pose), {ax}",
                            colour=c, width=2), row=i + 1, col=1)
        fig.update_yaxes(title_text=f"{ax} (mm)", row=i + 1, col=1)
    for i, side in enumerate(SIDES):
        fig.add_trace(trace(t, a["age"][:, i] * 1e3, f"packet age at the {side}",
                            colour=("#1f77b4", "#d62728")[i]), row=4, col=1)
    fig.update_yaxes(title_text="age (ms)", row=4, col=1)
    fig.update_xaxes(title_text="t (s)", row=4, col=1)
    return layout(fig, "Position tracking through the network (slave base {0})", height=720)


def forces(a: dict) -> go.Figure:
    """The force the operator side puts into the network against the force the slave puts
    on the environment, per axis (N, slave units)."""
    t = a["t"]
    fig = go.Figure()
    for i, ax in enumerate("xyz"):
        fig.add_trace(trace(t, a["f_slave"][:, i], f"slave F_s {ax} (slave_wrench)",
                            colour=AXIS_COLOURS[i], width=2))
        fig.add_trace(trace(t, a["f_master"][:, i], f"master F_m {ax} (master_wrench)",
                            colour=AXIS_COLOURS[i], dash="dash"))
    fig.update_yaxes(title_text="force (N, slave units)")
    fig.update_xaxes(title_text="t (s)")
    return layout(fig, "Force tracking: F_m (master port) against F_s (slave port)", 400)


def _list(v, scale, digits, unit) -> str:
    if not v:
        return DASH
    return " / ".join(num(x, scale, digits) for x in v) + (f" {unit}" if unit else "")


def table(ms: list[dict], labels: list[str]):
    """The measures of each run (a column per run): ``(header, rows)``."""
    spec = (("energy min (observer E)", "energy_min_J", 1e3, 3, "mJ"),
            ("passive (E >= -tolerance)", "passive", 1, 0, ""),
            ("energy tolerance", "passive_tol_J", 1e3, 3, "mJ"),
            ("int P_m dt at the end", "int_P_master_J", 1e3, 3, "mJ"),
            ("int P_s dt at the end", "int_P_slave_J", 1e3, 3, "mJ"),
            ("position RMS (slave - mapped master)", "position_rms_m", 1e3, 2, "mm"),
            ("position lag (slave behind master)", "position_lag_s", 1e3, 0, "ms"),
            ("force error RMS |F_m - F_s|", "force_error_rms_N", 1, 2, "N"),
            ("stable", "stable", 1, 0, ""),
            ("stiffness perceived at the master", "stiffness_perceived_N_m", 1e-3, 1,
             "kN/m"),
            ("stiffness of the environment", "stiffness_environment_N_m", 1e-3, 1, "kN/m"),
            ("transparency (perceived / environment)", "transparency", 1, 3, ""),
            ("held stiffness perceived (secant, whole press)", "stiffness_held_perceived_N_m",
             1e-3, 1, "kN/m"),
            ("held stiffness of the environment", "stiffness_held_environment_N_m", 1e-3, 1,
             "kN/m"),
            ("held transparency (the one to read under delay)", "transparency_held", 1, 3,
             ""))
    rows = [["architecture"] + [str(m.get("architecture", DASH)) for m in ms]]
    for key, label in (("delay_ms", "round-trip delay (ms)"), ("jitter_ms", "jitter (ms)"),
                       ("loss", "loss rate")):
        rows.append([label] + [tables.param(m.get(key, DASH)) for m in ms])
    rows += [[label] + [num(m.get(k), sc, d, u) for m in ms] for label, k, sc, d, u in spec]
    osc = [m.get("oscillation_amplitude") or {} for m in ms]
    for key in dict.fromkeys(k for o in osc for k in o):
        what, sc, d, u = OSCILLATION.get(key, (key, 1, 4, ""))
        rows.append([f"oscillation: {what} residual RMS"] + [num(o.get(key), sc, d, u)
                                                              for o in osc])
    rows.append(["dissipated by the passivity controllers (master / slave)"] +
                [_list(m.get("dissipated_J"), 1e3, 3, "mJ") for m in ms])
    rows.append(["packet age, mean (at master / at slave)"] +
                [_list(m.get("age_mean_s"), 1e3, 1, "ms") for m in ms])
    rows.append(["packet age, max (at master / at slave)"] +
                [_list(m.get("age_max_s"), 1e3, 1, "ms") for m in ms])
    rows.append(["packets arrived (at master / at slave)"] +
                [" / ".join(str(n) for n in m.get("packets_arrived", [])) or DASH for m in ms])
    return ["", *labels], rows


def section(m: dict, a: dict, label: str):
    """The page section ``(heading, items)`` of one network run."""
    items = [("html", tables.html(*table([m], [label or "run"])))]
    items.append(("figure", "Network energy (passivity observer, /network energy)",
                  energy(a, m)))
    fig = transparency(a, m)
    if fig is not None:
        items.append(("figure", "Transparency: force against penetration", fig))
    fig = tracking(a)
    if fig is not None:
        items.append(("figure", "Tracking through the network", fig))
    items.append(("figure", "Force tracking (/network master_wrench, slave_wrench)",
                  forces(a)))
    arch = m.get("architecture", "?")
    return (f"Network: {arch}, round trip {tables.param(m.get('delay_ms', 0.0))} "
            f"ms{' - ' + label if label else ''}", items)
