"""Replay report of a run, built from its MCAP log alone (never re-simulated).

``build_report(LOG, DIR)`` writes ``DIR/report.html`` (self-contained, interactive plotly
figures laid out like the thesis' Chapter 6) and ``DIR/metrics.json``.  Given several logs of
one scenario (e.g. free motion with ``smoothing`` none and sigmoid), one page overlays them.
"""

from __future__ import annotations

import json
from pathlib import Path

# metrics, page and figures (plotly, the kinematics) are imported by the functions that
# use them, so that ``twin --help`` (which imports twin.report.cli) stays light.

__all__ = ["build_report", "compute_metrics", "run_labels"]


def compute_metrics(mcap_path) -> dict:
    """The metrics of the run in ``mcap_path`` (what ``build_report`` writes to metrics.json),
    or of a ``twin.log.Run`` already read or held in memory (``Run.from_rows``)."""
    from twin.log import Run, read_run

    from . import metrics

    run = mcap_path if isinstance(mcap_path, Run) else read_run(mcap_path)
    m, _ = metrics.compute(run)
    m["source"] = str(run.path)
    return m


def run_labels(ms: list[dict], paths) -> list[str]:
    """A label per run of an overlay: the parameters in which the runs differ
    (``smoothing=sigmoid``), else the file's name; ``[""]`` for a single run."""
    if len(ms) == 1:
        return [""]
    params = [m["parameters"] or {} for m in ms]
    keys = sorted({k for p in params for k in p if k != "faults"})
    differ = [k for k in keys if len({json.dumps(p.get(k)) for p in params}) > 1]
    if differ:
        labels = [", ".join(f"{k}={p.get(k)}" for k in differ) for p in params]
    else:
        labels = [Path(str(p)).parent.name + "/" + Path(str(p)).name for p in paths]
    if len(set(labels)) < len(labels):  # same parameters, same name: number them
        labels = [f"{k + 1}: {lb}" for k, lb in enumerate(labels)]
    return labels


def build_report(mcap_path, out_dir, run=None) -> dict:
    """Write ``out_dir/report.html`` and ``out_dir/metrics.json``; return the metrics.

    ``mcap_path``: a log, or a list of logs of one scenario to overlay in one page (then
    metrics.json is ``{"scenario", "labels", "runs": [metrics of each run]}``).  ``run``: the
    log(s) already read (``read_run``), else they are read here.  A truncated log is
    reported on what it holds (``truncated`` and ``notice`` in the metrics say so)."""
    from twin.log import read_run

    from . import html, metrics, page

    paths = list(mcap_path) if isinstance(mcap_path, list | tuple) else [mcap_path]
    runs = list(run) if isinstance(run, list | tuple) else [run] * len(paths)
    runs = [r if r is not None else read_run(p) for r, p in zip(runs, paths, strict=True)]
    ms, arrays = [], []
    for r, p in zip(runs, paths, strict=True):
        m, a = metrics.compute(r)
        m["source"] = str(p)
        ms.append(m)
        arrays.append(a)
    scen = {m["scenario"] for m in ms}
    if len(scen) > 1:
        raise ValueError(f"an overlay needs runs of one scenario, got {sorted(map(str, scen))}")
    labels = run_labels(ms, paths)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = ms[0] if len(ms) == 1 else {"scenario": ms[0]["scenario"], "labels": labels,
                                        "runs": ms}
    (out / "metrics.json").write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    title = f"Run report: {ms[0]['scenario']}" + (
        f" ({len(ms)} runs overlaid: {'; '.join(labels)})" if len(ms) > 1 else "")
    doc = html.render(title, [str(p) for p in paths], page.sections(runs, ms, arrays, labels))
    (out / "report.html").write_text(doc, encoding="utf-8")
    return result
