"""The report's tables: every value with its unit and a sensible number of digits.

A table is ``(header, rows)``: ``header`` the column titles, ``rows`` lists of cells already
formatted as text (:func:`num`, :func:`lag`).  Several runs of an overlay are columns.
"""

from __future__ import annotations

from html import escape

DASH = "\u2013"


def num(v, scale: float = 1.0, digits: int = 2, unit: str = "") -> str:
    """``v * scale`` with ``digits`` decimals and the unit, or a dash for a missing value."""
    if v is None or isinstance(v, bool):
        return DASH if v is None else ("yes" if v else "no")
    text = f"{float(v) * scale:.{digits}f}"
    return f"{text} {unit}".rstrip()


def sci(v, unit: str = "") -> str:
    return DASH if v is None else f"{float(v):.2g} {unit}".rstrip()


def pct(v, digits: int = 1) -> str:
    return DASH if v is None else f"{100 * float(v):.{digits}f} %"


def lag(entry: dict | None, search_ms: float) -> str:
    """A lag (ms) from ``{"lag_ms", "at_search_limit"}``: ``> 200 ms`` at the search's edge
    (the true lag is at least that), a dash when no axis moved."""
    if not entry or entry.get("lag_ms") is None:
        return DASH
    if entry.get("at_search_limit"):
        return f"> {search_ms:.0f} ms (search limit)"
    return f"{entry['lag_ms']:.0f} ms"


def param(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):  # scripted faults
        return f"{len(v)} scripted" if v else "none"
    return str(v)


def html(header, rows, cls: str = "") -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(str(c))}</td>" if i else
                                    f"<th>{escape(str(c))}</th>" for i, c in enumerate(r))
                   + "</tr>" for r in rows)
    return f"<table class='{cls}'><tr>{head}</tr>{body}</table>"


def summary(ms, labels):
    rows = [["status"] + [m["status"] for m in ms],
            ["seed"] + [str(m["seed"]) for m in ms],
            ["duration"] + [num(m["t_end_s"], digits=3, unit="s") for m in ms]]
    if any(m.get("notice") for m in ms):
        rows.append(["log"] + [m.get("notice") or "whole" for m in ms])
    rows.append(["log values"] + [m.get("log_resolution", "exact") for m in ms])
    rows.append(["events (by level)"] + [", ".join(f"{k} {v}" for k, v in
                                                   m["events"]["by_level"].items()) or "none"
                                         for m in ms])
    if any(m.get("jumps") for m in ms):
        rows.append(["jumps (pose_ref step > 5 mm)"] +
                    [str(m["jumps"]["count"]) if m.get("jumps") else DASH for m in ms])
    if any(m.get("branch_switches") for m in ms):
        rows.append(["IK branch switches (joint step > 0.2 rad)"] +
                     [str(m["branch_switches"]["count"]) if m.get("branch_switches") else DASH
                      for m in ms])
    rows.append(["loop-closure violation, max"] +
                [sci(m["closure_violation_max_m"], "m") for m in ms])
    rows.append(["F/T tared at"] + [num((m.get("ft_tare") or {}).get("t_s"), digits=3,
                                        unit="s") for m in ms])
    return ["", *labels], rows


def parameters(ms, labels):
    keys = sorted({k for m in ms for k in (m["parameters"] or {})})
    rows = [[k] + [param((m["parameters"] or {}).get(k, DASH)) for m in ms] for k in keys]
    return ["parameter", *labels], rows


def tracking(trs, labels):
    s = trs[0].get("lag_search_max_ms", 200.0)
    rows = []
    for ax in "xyz":
        rows.append([f"position RMS error {ax}"] +
                    [num(tr["position_rms_m"][ax], 1e3, 2, "mm") for tr in trs])
    rows += [["position RMS error, total"] + [num(tr["position_rms_total_m"], 1e3, 2, "mm")
                                             for tr in trs],
             ["position error, max"] + [num(tr["position_max_m"], 1e3, 2, "mm") for tr in trs],
             ["orientation RMS error (angle of R_cmd^T R_act)"] +
             [num(tr["orientation_rms_deg"], 1, 2, "deg") for tr in trs]]
    for name in ("yaw", "pitch", "roll"):
        rows.append([f"{name} RMS error"] + [num(tr["rpy_rms_deg"][name], 1, 2, "deg")
                                             for tr in trs])
    axes = sorted({a for tr in trs for a in tr["lag_per_axis"]})
    for ax in axes:
        rows.append([f"lag {ax}: pose behind pose_cmd"] +
                    [lag(tr["lag_per_axis"].get(ax), s) for tr in trs])
        for part, what in (("smoothing", "pose_ref behind pose_cmd (smoothing)"),
                           ("controller", "pose behind pose_ref (controller)")):
            if any(f"lag_{part}" in tr for tr in trs):
                rows.append([f"lag {ax}: {what}"] +
                            [lag(tr.get(f"lag_{part}", {}).get("per_axis", {}).get(ax), s)
                             for tr in trs])
    rows.append(["lag, median over moving axes"] +
                [lag({"lag_ms": tr["lag_ms"], "at_search_limit": tr["lag_at_search_limit"]}, s)
                 for tr in trs])
    return ["", *labels], rows


def pushes(ff):
    names = [f"A{i + 1}" for i in range(7)]
    header = ["push (master axis)", "sensor axis", "sensed F (Fx, Fy, Fz)",
              "rendered F in {B} (x, y, z)", *[f"{n} (mA)" for n in names],
              "near zero / loaded", "loaded spread", "pattern"]
    rows = []
    for p in ff["pushes"]:
        cur = p.get("mean_current_A") or {}
        sf, rf = p.get("sensed_force_N"), p.get("rendered_force_N")
        rows.append([f"{p['push']} ({p['master_axis']})", p.get("sensor_axis", DASH),
                     ", ".join(num(v, digits=2) for v in sf) + " N" if sf else DASH,
                     ", ".join(num(v, digits=3) for v in rf) + " N" if rf else DASH,
                     *[num(cur.get(n), 1e3, 1) for n in names],
                     pct(p.get("near_zero_over_loaded")), pct(p.get("loaded_spread")),
                     verdict(p["passed"]) + f" ({ff['tolerance']:.0%})"])
    return header, rows


def contact(cs, labels):
    spec = (("table top height", "table_height_m", 1e3, 1, "mm"),
            ("commanded depth below the top", "commanded_depth_m", 1e3, 2, "mm"),
            ("penetration (table top - min tool z)", "penetration_m", 1e3, 3, "mm"),
            ("contact duration (|F| > 2 N)", "contact_duration_s", 1, 3, "s"),
            ("mean |sensed F| in contact", "sensed_force_mean_N", 1, 2, "N"),
            ("max |sensed F|", "sensed_force_max_N", 1, 2, "N"),
            ("mean |rendered F| in contact", "rendered_force_mean_N", 1, 3, "N"),
            ("rendered / sensed", "rendered_over_sensed", 1, 4, ""),
            ("force_scale", "force_scale", 1, 4, ""),
            ("max master joint speed", "master_speed_max_rad_s", 1, 2, "rad/s"),
            ("master stable (<= 5 rad/s, no error event)", "master_stable", 1, 0, ""))
    rows = [[label] + [num(c.get(k), sc, d, u) for c in cs] for label, k, sc, d, u in spec]
    return ["", *labels], rows


def verdict(passed: bool | None) -> str:
    """A pattern check's outcome: PASS, FAIL, or "not evaluated" (None: not in the log)."""
    return "not evaluated" if passed is None else "PASS" if passed else "FAIL"
