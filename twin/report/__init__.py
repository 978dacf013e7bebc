"""Replay report of a run, built from its MCAP log alone (never re-simulated)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# html, metrics and plots (matplotlib, the kinematics) are imported by the functions that
# use them, so that ``twin --help`` (which imports twin.report.cli) stays light.

__all__ = ["build_report", "compute_metrics"]


def compute_metrics(mcap_path) -> dict:
    """The metrics of the run in ``mcap_path`` (what ``build_report`` writes to metrics.json)."""
    from twin.log import read_run

    from . import metrics

    m, _ = metrics.compute(read_run(mcap_path))
    m["source"] = str(mcap_path)
    return m


def _images(run, m: dict, arrays: dict) -> list[tuple[str, bytes]]:
    from . import metrics, plots

    out = []
    params = m["parameters"] or {}
    if "tracking" in arrays:
        out.append(("Master (mapped) and slave pose", plots.tracking(arrays["tracking"])))
        out.append(("Tracking errors", plots.tracking_errors(arrays["tracking"])))
    windows = ()
    if m.get("force_feedback"):
        windows = [tuple(p["hold_s"]) for p in m["force_feedback"]["pushes"]]
    ft = metrics._series(run, "/slave/wrench")
    if ft is not None:
        out.append(("Sensed force and torque (/slave/wrench)",
                    plots.wrench(ft["t"], ft["force"], ft["torque"],
                                 "Sensed wrench (F/T sensor frame)", windows)))
    mot = metrics._series(run, "/master/motors")
    if mot is not None and m["scenario"] in ("force-feedback", "contact"):
        out.append(("Master motor currents", plots.currents(mot["t"], mot["current"], windows)))
    wc = metrics._series(run, "/master/wrench_cmd")
    if wc is not None and m["scenario"] in ("force-feedback", "contact"):
        out.append(("Rendered wrench (/master/wrench_cmd)",
                    plots.wrench(wc["t"], wc["force"], wc["torque"],
                                 "Rendered wrench at O6 in {B}", windows)))
    pose = metrics._series(run, "/slave/pose")
    if m.get("contact") and pose is not None and ft is not None and wc is not None:
        i, j = metrics._align(ft, wc)
        out.append(("Contact", plots.contact(
            pose["t"], pose["pose.position"][:, 2], float(params["table_height"]),
            ft["t"][i], np.linalg.norm(ft["force"][i], axis=1),
            np.linalg.norm(wc["force"][j], axis=1), float(params.get("force_scale") or 0))))
    clo = metrics._series(run, "/closure")
    if clo is not None:
        out.append(("Loop closure", plots.closure(clo["t"], clo["violation_max"])))
    return out


def build_report(mcap_path, out_dir, run=None) -> dict:
    """Write ``out_dir/report.html`` and ``out_dir/metrics.json``; return the metrics.
    ``run``: the log already read (``read_run(mcap_path)``), else it is read here.  A
    truncated log is reported on what it holds (``truncated`` and ``notice`` in the
    metrics say so)."""
    from twin.log import read_run

    from . import html, metrics

    if run is None:
        run = read_run(mcap_path)
    m, arrays = metrics.compute(run)
    m["source"] = str(mcap_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(m, indent=2, allow_nan=False) + "\n")
    page = html.render(m, _images(run, m, arrays), run.events())
    (out / "report.html").write_text(page, encoding="utf-8")
    return m
