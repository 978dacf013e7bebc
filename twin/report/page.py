"""What the report page holds, section by section, for one run or an overlay of runs.

Free motion: the tracking table and the six figures of Figures 6.2-6.13 (every run
overlaid).  Force feedback: the sensor-to-master mapping, the push table, the signed current
bars and one figure pair per push (Figures 6.15-6.20).  Contact: its table, the penetration
and the forces.  Then, per run, the F/T reading and the rendered wrench over the whole run,
the loop closure and the events.
"""

from __future__ import annotations

from html import escape

from . import figures, figures_force, html, network_page, tables
from .metrics import _ft, _series


def _tare_note(ms, labels) -> str:
    parts = []
    for m, label in zip(ms, labels, strict=True):
        t = m.get("ft_tare")
        if not t:
            continue
        untared = t.get("untared_force_mean_N")
        parts.append(
            f"{escape(label) + ': ' if label else ''}the F/T sensor is tared at t = "
            f"{t['t_s']:.3f} s (tare_at {t['tare_at_s']:.3f} s, from {escape(t['source'])}, "
            f"plus its {t['samples']}-sample window). The {t['excluded_samples']} "
            f"/slave/wrench samples before it"
            + (f" (mean |F| {untared:.2f} N: the tool's weight, untared)" if untared else "")
            + " are <b>excluded from every metric</b> and not drawn.")
    return f"<p class='note'>{'<br>'.join(parts)}</p>" if parts else ""


def _mapping_note(amap) -> str:
    if not amap:
        return ""
    text = ", ".join(amap["text"])
    fit = ""
    if amap.get("fitted_vs_formula_deg") is not None:
        fit = (f" Checked on the log: the rotation fitted from /slave/wrench to "
               f"/master/wrench_cmd ({amap['fit_samples']} samples above 2 N) is "
               f"{amap['fitted_vs_formula_deg']:.2f} deg from it, with scale "
               f"{amap['fitted_scale']:.4f}.")
    return (f"<p class='note'>Sensor-to-master axis mapping: <b>{escape(text)}</b> "
            f"({escape(amap['formula'])}, R_map from twin.controllers.mapping, R_0_6 the "
            f"logged tool orientation).{escape(fit)}</p>")


def _force_feedback(run, m, label):
    ff = m["force_feedback"]
    params = m["parameters"] or {}
    mot, tare_t = _series(run, "/master/motors"), (m.get("ft_tare") or {}).get("t_s")
    ft = _ft(run, {"t_s": tare_t if tare_t is not None else -1.0})
    items = [("html", _mapping_note(ff.get("sensor_to_master"))),
             ("html", tables.html(*tables.pushes(ff))),
             ("figure", "Signed mean motor currents over each hold",
              figures_force.current_bars(ff))]
    for cap, fig in figures_force.push_pairs(ft, mot, ff, float(params.get("ramp", 0.0))):
        items.append(("figure", cap, fig))
    return (f"Force feedback{' - ' + label if label else ''} (thesis §6.2, Figures "
            "6.15-6.20)", items)


def _contact(run, m, label):
    tare_t = (m.get("ft_tare") or {}).get("t_s")
    ft = _ft(run, {"t_s": tare_t if tare_t is not None else -1.0})
    figs = figures_force.contact(_series(run, "/slave/pose"), _series(run, "/slave/pose_cmd"),
                                 _series(run, "/slave/pose_ref"), m["contact"], ft,
                                 _series(run, "/master/wrench_cmd"), tare_t)
    items = [("html", tables.html(*tables.contact([m["contact"]], [label or "run"])))]
    if m["contact"].get("sensor_to_master"):
        items.insert(0, ("html", _mapping_note(m["contact"]["sensor_to_master"])))
    return (f"Contact{' - ' + label if label else ''}",
            items + [("figure", cap, fig) for cap, fig in figs])


def _overview(run, m, label):
    items = []
    tare_t = (m.get("ft_tare") or {}).get("t_s")
    windows = [tuple(p["hold_s"]) for p in (m.get("force_feedback") or {}).get("pushes", [])]
    ft = _ft(run, {"t_s": tare_t if tare_t is not None else -1.0})
    amap = (m.get("force_feedback") or m.get("contact") or {}).get("sensor_to_master")
    if ft is not None:
        items.append(("figure", "Sensed wrench over the run (/slave/wrench)",
                      figures_force.wrench(ft, "Sensed wrench (F/T sensor frame, tared)",
                                           tare_t, windows, amap=amap)))
    wc = _series(run, "/master/wrench_cmd")
    if wc is not None and m["scenario"] in ("force-feedback", "contact"):
        items.append(("figure", "Rendered wrench (/master/wrench_cmd)",
                      figures_force.wrench(wc, "Rendered wrench at O6 in the master base {B}",
                                           None, windows)))
    clo = _series(run, "/closure")
    if clo is not None:
        items.append(("figure", "Loop closure", figures.closure(clo["t"], clo["violation_max"])))
    evs = run.events()
    items.append(("html", f"<h3>Events ({len(evs)})</h3>" + html.events(evs)))
    return (f"Whole run{' - ' + label if label else ''}", items)


def sections(runs, ms, arrays, labels):
    """The page's sections for ``runs`` (``twin.log.Run``), their metrics ``ms`` and
    plotting arrays, with ``labels`` naming each run (``""`` for a single run)."""
    cols = [lb or "run" for lb in labels]
    out = [("Summary", [("html", tables.html(*tables.summary(ms, cols))),
                        ("html", _tare_note(ms, labels)),
                        ("html", tables.html(*tables.parameters(ms, cols)))])]
    trs = [m.get("tracking") for m in ms]
    if all(trs):
        items = [("html", tables.html(*tables.tracking(trs, cols)))]
        if ms[0]["scenario"] == "free-motion":
            runs_a = [(lb, a["tracking"]) for lb, a in zip(labels, arrays, strict=True)]
            items += [("figure", cap, fig) for cap, fig in figures.free_motion(runs_a)]
        fm = ms[0]["scenario"] == "free-motion"
        out.append(("Tracking: slave /slave/pose against the master mapped into the slave "
                    "base (/slave/pose_cmd)" + ("; thesis §6.1, Figures 6.2-6.13" if fm else ""),
                    items))
    for run, m, a, label in zip(runs, ms, arrays, labels, strict=True):
        if m.get("force_feedback"):
            out.append(_force_feedback(run, m, label))
        if m.get("contact"):
            out.append(_contact(run, m, label))
        if m.get("network"):
            out.append(network_page.section(m["network"], a["network"], label))
    for run, m, label in zip(runs, ms, labels, strict=True):
        out.append(_overview(run, m, label))
    return out
