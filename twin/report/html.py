"""Self-contained HTML page of a run: metrics tables, PNG plots as base64 data URIs."""

from __future__ import annotations

import base64
import json
from html import escape


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict | list):
        return escape(json.dumps(v, default=str))
    return escape(str(v))


def _table(rows) -> str:
    body = "".join(f"<tr><th>{escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _summary_rows(m: dict):
    yield "scenario", m["scenario"]
    yield "seed", m["seed"]
    yield "status", m["status"]
    if m.get("notice"):
        yield "log", m["notice"]
    yield "duration (s)", m["t_end_s"]
    yield "loop-closure violation max (m)", m["closure_violation_max_m"]
    yield "events by level", m["events"]["by_level"]
    if m.get("jumps"):
        yield f"jumps (pose_ref step > {m['jumps']['threshold_m']} m)", m["jumps"]["count"]
    if m.get("branch_switches"):
        b = m["branch_switches"]
        yield f"IK branch switches (joint step > {b['threshold_rad']} rad)", b["count"]


def _tracking_rows(tr: dict):
    for ax, v in tr["position_rms_m"].items():
        yield f"position RMS error {ax} (mm)", None if v is None else v * 1e3
    yield "position RMS error total (mm)", tr["position_rms_total_m"] * 1e3
    yield "orientation RMS error (deg)", tr["orientation_rms_deg"]
    for ax, v in tr["rpy_rms_deg"].items():
        yield f"{ax} RMS error (deg)", v
    for ax, v in tr["lag_per_axis"].items():
        yield f"lag {ax} (ms)", v["lag_ms"]
    yield "lag, median over moving axes (ms)", tr["lag_ms"]


def _ff_rows(ff: dict):
    for p in ff["pushes"]:
        k = p["push"]
        yield f"push {k} (master {p['master_axis']}) mean |I| over hold (A)", \
            p["mean_abs_current_A"]
        yield f"push {k} near-zero / loaded {p['near_zero']} / {p['loaded']}", \
            p["near_zero_over_loaded"]
        yield f"push {k} loaded currents spread (max/min - 1)", p["loaded_spread"]
        if "pair_spread" in p:
            yield f"push {k} spread within each five-bar", p["pair_spread"]
        yield f"push {k} pattern (tolerance {ff['tolerance']:.0%})", \
            "PASS" if p["passed"] else "FAIL"


def _contact_rows(c: dict):
    labels = {"penetration_m": "penetration depth (m)", "min_tool_z_m": "min tool z (m)",
              "table_height_m": "table height (m)",
              "sensed_force_mean_N": "mean |sensed F| in contact (N)",
              "rendered_force_mean_N": "mean |rendered F| in contact (N)",
              "rendered_over_sensed": "rendered / sensed", "force_scale": "force_scale",
              "contact_duration_s": "contact duration (s)",
              "master_speed_max_rad_s": "max master joint speed (rad/s)",
              "master_stable": "master stable"}
    for k, label in labels.items():
        if k in c:
            yield label, c[k]


CSS = """body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}
table{border-collapse:collapse;margin:0.5em 0}th,td{border:1px solid #ccc;padding:2px 8px;
text-align:left;font-size:90%}th{background:#f4f4f4}img{max-width:100%}
.warning{color:#a60}.error{color:#c00}"""


def render(m: dict, images: list[tuple[str, bytes]], events) -> str:
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>twin report: "
             f"{escape(str(m['scenario']))}</title><style>{CSS}</style></head><body>",
             f"<h1>Run report: {escape(str(m['scenario']))}</h1>",
             f"<p>{escape(str(m.get('source', '')))}</p>",
             "<h2>Summary</h2>", _table(_summary_rows(m)),
             "<h2>Parameters</h2>", _table(sorted((m["parameters"] or {}).items()))]
    if m.get("tracking"):
        parts += ["<h2>Tracking (slave/pose vs slave/pose_cmd)</h2>",
                  _table(_tracking_rows(m["tracking"]))]
    if m.get("force_feedback"):
        parts += ["<h2>Force feedback</h2>", _table(_ff_rows(m["force_feedback"]))]
    if m.get("contact"):
        parts += ["<h2>Contact</h2>", _table(_contact_rows(m["contact"]))]
    parts.append("<h2>Plots</h2>")
    for title, png in images:
        parts.append(f"<h3>{escape(title)}</h3><img alt='{escape(title)}' "
                     f"src='{data_uri(png)}'>")
    parts.append(f"<h2>Events ({len(events)})</h2><table><tr><th>t (s)</th><th>level</th>"
                 "<th>text</th></tr>")
    parts += [f"<tr class='{escape(lvl)}'><td>{t:.3f}</td><td>{escape(lvl)}</td>"
              f"<td>{escape(text)}</td></tr>" for t, lvl, text in events]
    parts.append("</table></body></html>")
    return "\n".join(parts)
