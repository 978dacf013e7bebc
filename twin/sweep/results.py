"""Results of a sweep: each run's record under ``DIR/runs/<id>/``, metrics by dotted path,
and the table of every run (``DIR/results.parquet`` and ``DIR/results.csv``).

A run's folder holds ``result.json`` (its row: parameters, seed, status, error, wall time,
worker, code version), ``summary.json`` (the run summary), ``metrics.json`` (the report's
metrics, when a metric needs them) and ``SCENARIO.mcap`` when logs are kept.  The table is
built from these records, in the spec's order (point by point, seed by seed), so it is the
same whichever worker ran what, and a resumed sweep rebuilds it from what is on disk.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

from twin._outputs import write_bytes_atomic, write_text_atomic

from .spec import Run, Spec, metric_source

#: Columns after the parameters and before the metrics, and the last ones.
ROW_HEAD = ("seed", "status")
ROW_TAIL = ("wall_s", "worker", "error", "run")
#: Statuses of a run: ``twin run``'s ("completed", "interrupted", "error") or "error"
#: when the run raised before its summary (a parameter the builder refuses, a dead worker).
OK = "completed"
MISSING = object()


def lookup(doc, path: str):
    """The value at dotted ``path`` in ``doc`` (dicts, lists by index), or MISSING."""
    cur = doc
    for part in path.split("."):
        if isinstance(cur, dict) and part in cur:
            cur = cur[part]
        elif isinstance(cur, list) and part.isdigit() and int(part) < len(cur):
            cur = cur[int(part)]
        else:
            return MISSING
    return cur


def metric_value(path: str, summary: dict | None, report: dict | None):
    """A metric of one run: from the summary, then the report (``summary.``/``report.`` in
    front picks one); MISSING when neither has it."""
    head, _, rest = path.partition(".")
    if head == "summary":
        return lookup(summary, rest) if summary else MISSING
    if head == "report":
        return lookup(report, rest) if report else MISSING
    if summary is not None and metric_source(path) == "summary":
        v = lookup(summary, path)
        if v is not MISSING:
            return v
    return lookup(report, path) if report else MISSING


def run_dir(out: Path, run: Run) -> Path:
    return Path(out) / "runs" / run.run_id


def save_run(out: Path, spec: Spec, run: Run, res: dict, code: str) -> dict:
    """Write one finished run's folder from the worker's answer ``res``; return its record."""
    d = run_dir(out, run)
    d.mkdir(parents=True, exist_ok=True)
    summary, report = res.get("summary"), res.get("report")
    if res.get("mcap") is not None:
        log = d / f"{spec.scenario}.mcap"
        write_bytes_atomic(log, res["mcap"])
    else:
        log = None
    if summary is not None:
        summary = {**summary, "log": str(log) if log is not None else None}
        write_text_atomic(d / "summary.json", json.dumps(summary, indent=2) + "\n")
    if report is not None:
        report = {**report, "source": str(log) if log is not None else None}
        write_text_atomic(d / "metrics.json", json.dumps(report, indent=2) + "\n")
    record = {"run": run.run_id, "scenario": spec.scenario, "code": code,
              "parameters": run.params, "seed": run.seed, "status": res["status"],
              "error": res.get("error"), "wall_s": res["wall_s"], "worker": res["worker"],
              "has_report": report is not None}
    write_text_atomic(d / "result.json", json.dumps(record, indent=2) + "\n")  # last
    return record


def load_run(out: Path, spec: Spec, run: Run) -> tuple[dict, dict | None, dict | None] | None:
    """A finished run's (record, summary, report) from its folder, or None when it has no
    complete record (never run, interrupted while saving, or of another code version)."""
    d = run_dir(out, run)
    try:
        record = json.loads((d / "result.json").read_text())
        summary = json.loads((d / "summary.json").read_text()) if (
            d / "summary.json").is_file() else None
        report = json.loads((d / "metrics.json").read_text()) if (
            d / "metrics.json").is_file() else None
    except (OSError, ValueError):
        return None
    if record.get("run") != run.run_id:
        return None
    return record, summary, report


def reusable(loaded, spec: Spec) -> bool:
    """Whether ``--resume`` can keep a stored run: completed, with every metric's source
    (the report's metrics are there when a metric needs them) and its log if kept."""
    if loaded is None:
        return False
    record, summary, report = loaded
    if record.get("status") != OK or summary is None:
        return False
    if spec.needs_report and report is None:
        return False
    return not spec.keep_logs or bool(summary.get("log")) and Path(summary["log"]).is_file()


def _cell(v):
    """A metric value as a table cell: numbers and bools as they are, None and missing as
    null, anything else (a dict, a list) as its JSON text."""
    if v is MISSING or v is None:
        return None
    if isinstance(v, bool | int | str):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return json.dumps(v, sort_keys=True)


def param_columns(spec: Spec) -> list[str]:
    """The swept keys, then the fixed ones ([set])."""
    return list(spec.swept) + [k for k in spec.fixed if k not in spec.swept]


def columns(spec: Spec) -> list[str]:
    return param_columns(spec) + list(ROW_HEAD) + list(spec.metrics) + list(ROW_TAIL)


def make_row(spec: Spec, run: Run, record: dict, summary, report) -> dict:
    row = {k: run.params[k] for k in param_columns(spec)}
    row["seed"] = run.seed
    row["status"] = record["status"]
    for m in spec.metrics:
        row[m] = _cell(metric_value(m, summary, report))
    row["wall_s"] = float(record["wall_s"])
    row["worker"] = record["worker"]
    row["error"] = record.get("error")
    row["run"] = run.run_id
    return row


def missing_metrics(spec: Spec, rows: list[dict]) -> list[str]:
    """Metrics that no completed run has (a path that names nothing in this scenario)."""
    done = [r for r in rows if r["status"] == OK]
    return [m for m in spec.metrics if done and all(r[m] is None for r in done)]


def _arrow_type(values, pa):
    vals = [v for v in values if v is not None]
    if vals and all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return pa.int64()
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
        return pa.float64()  # an all-null column too
    return pa.string()


def to_arrow(rows: list[dict], cols: list[str]):
    import pyarrow as pa

    arrays, fields = [], []
    for c in cols:
        values = [r.get(c) for r in rows]
        t = _arrow_type(values, pa)
        if t == pa.string():
            values = [None if v is None else v if isinstance(v, str) else json.dumps(v)
                      for v in values]
        elif t == pa.float64():
            values = [None if v is None else float(v) for v in values]
        arrays.append(pa.array(values, type=t))
        fields.append(pa.field(c, t))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def write_tables(out: Path, rows: list[dict], cols: list[str]) -> tuple[Path, Path]:
    """``out/results.parquet`` and ``out/results.csv``, each written atomically."""
    import pyarrow.parquet as pq

    out = Path(out)
    table = to_arrow(rows, cols)
    pq_path = out / "results.parquet"
    fd, tmp = tempfile.mkstemp(prefix=".results-", suffix=".parquet.tmp", dir=out)
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, pq_path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else r[c] for c in cols])
    csv_path = out / "results.csv"
    write_text_atomic(csv_path, buf.getvalue())
    return pq_path, csv_path


def read_table(path: Path) -> list[dict]:
    """The rows of a ``results.parquet`` (for tests and scripts)."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
