"""``DIR/summary.html``: one plot per metric against each swept parameter (the mean over
seeds at each value, the spread as min-max bars, one line per combination of the other
swept keys when there are few), the best point for the spec's objective, and the failed
runs.  Self-contained: the plots are PNGs embedded as base64."""

from __future__ import annotations

import base64
import html
import io
import math
from collections import defaultdict

from . import results as R
from .spec import Spec

#: More combinations of the other swept keys than this: one cloud of points instead.
MAX_LINES = 8


def _num(v) -> float | None:
    """A plottable number: ints, finite floats, bools as 0 and 1; else None."""
    if not isinstance(v, int | float):
        return None
    return float(v) if math.isfinite(v) else None


def point_stats(spec: Spec, rows: list[dict], metric: str) -> list[dict]:
    """Per design point (the swept keys' values): the metric's mean, min, max and the number
    of completed seeds with a number, in the spec's point order."""
    groups: dict[tuple, list[float]] = defaultdict(list)
    order: list[tuple] = []
    for r in rows:
        key = tuple(r[k] for k in spec.swept)
        if key not in groups:
            order.append(key)
            groups[key] = []
        v = _num(r.get(metric)) if r["status"] == R.OK else None
        if v is not None:
            groups[key].append(v)
    out = []
    for key in order:
        vals = groups[key]
        point = dict(zip(spec.swept, key, strict=True))
        if vals:
            out.append({"point": point, "n": len(vals), "mean": sum(vals) / len(vals),
                        "min": min(vals), "max": max(vals)})
        else:
            out.append({"point": point, "n": 0, "mean": None, "min": None, "max": None})
    return out


def best_point(spec: Spec, rows: list[dict]) -> dict | None:
    """The point with the best mean of the objective over its seeds (every seed completed
    with a number), or None without an objective or such a point."""
    if spec.objective is None:
        return None
    m, goal = spec.objective["metric"], spec.objective["goal"]
    stats = [s for s in point_stats(spec, rows, m) if s["n"] == len(spec.seeds)]
    if not stats:
        return None
    pick = min if goal == "min" else max
    return pick(stats, key=lambda s: s["mean"])


def _plot(spec: Spec, stats: list[dict], metric: str, key: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [k for k in spec.swept if k != key]
    xs = sorted({s["point"][key] for s in stats}, key=lambda v: (str(type(v)), v))
    numeric = all(_num(x) is not None and not isinstance(x, bool) for x in xs)
    pos = (lambda v: float(v)) if numeric else (lambda v: xs.index(v))
    lines: dict[tuple, list[dict]] = defaultdict(list)
    for s in stats:
        lines[tuple(s["point"][k] for k in others)].append(s)
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=90)
    if len(lines) <= MAX_LINES:
        for combo, pts in lines.items():
            pts = sorted((p for p in pts if p["mean"] is not None),
                         key=lambda p: pos(p["point"][key]))
            if not pts:
                continue
            x = [pos(p["point"][key]) for p in pts]
            y = [p["mean"] for p in pts]
            err = [[p["mean"] - p["min"] for p in pts], [p["max"] - p["mean"] for p in pts]]
            label = ", ".join(f"{k}={v}" for k, v in zip(others, combo, strict=True)) or None
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=label)
        if others and len(lines) > 1:
            ax.legend(fontsize=7)
    else:
        pts = [p for p in stats if p["mean"] is not None]
        ax.errorbar([pos(p["point"][key]) for p in pts], [p["mean"] for p in pts],
                    yerr=[[p["mean"] - p["min"] for p in pts],
                          [p["max"] - p["mean"] for p in pts]],
                    fmt="o", capsize=2, alpha=0.7)
    if not numeric:
        ax.set_xticks(range(len(xs)), [str(x) for x in xs])
    ax.set_xlabel(key)
    ax.set_ylabel(metric, fontsize=8)
    ax.set_title(f"{metric} vs {key} (mean over {len(spec.seeds)} seed(s), bars min-max)",
                 fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return html.escape(str(v))


def render(spec: Spec, rows: list[dict], outcome=None) -> str:
    """The page, as HTML text."""
    e = html.escape
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>Sweep "
             f"{e(spec.path.name)}</title><style>body{{font-family:sans-serif;margin:2em;"
             f"max-width:1000px}}table{{border-collapse:collapse;font-size:90%}}td,th{{border:"
             f"1px solid #ccc;padding:2px 6px}}img{{max-width:100%}}</style></head><body>",
             f"<h1>Sweep {e(spec.path.name)}: {e(spec.scenario)}</h1>"]
    ok = sum(1 for r in rows if r["status"] == R.OK)
    parts.append(f"<p>{len(rows)} run(s) in the table, {ok} completed, {len(rows) - ok} "
                 f"failed; {spec.n_runs} in the spec ({len(spec.points)} point(s) x "
                 f"{len(spec.seeds)} seed(s): {e(str(spec.seeds))}); design "
                 f"{e(spec.design or 'none')} over {e(', '.join(spec.swept) or '-')}; fixed "
                 f"{e(', '.join(f'{k}={v}' for k, v in spec.fixed.items()) or '-')}.</p>")
    if outcome is not None and outcome.interrupted:
        parts.append("<p><b>Interrupted</b>: the table holds the runs that finished.</p>")
    best = best_point(spec, rows)
    if spec.objective is not None:
        o = spec.objective
        parts.append(f"<h2>Best point: {e(o['goal'])} of {e(o['metric'])}</h2>")
        if best is None:
            parts.append("<p>No point has every seed completed with a number.</p>")
        else:
            cells = "".join(f"<tr><th>{e(k)}</th><td>{_fmt(v)}</td></tr>"
                            for k, v in best["point"].items())
            parts.append(f"<table>{cells}<tr><th>mean</th><td>{_fmt(best['mean'])}</td></tr>"
                         f"<tr><th>min-max</th><td>{_fmt(best['min'])} - {_fmt(best['max'])}"
                         f"</td></tr><tr><th>seeds</th><td>{best['n']}</td></tr></table>")
    parts.append("<h2>Metrics</h2>")
    for metric in spec.metrics:
        stats = point_stats(spec, rows, metric)
        if not any(s["mean"] is not None for s in stats):
            parts.append(f"<p>{e(metric)}: no completed run has a number for it.</p>")
            continue
        if not spec.swept:
            s = stats[0]
            parts.append(f"<p>{e(metric)}: mean {_fmt(s['mean'])} (min {_fmt(s['min'])}, "
                         f"max {_fmt(s['max'])}, {s['n']} seed(s))</p>")
            continue
        for key in spec.swept:
            png = base64.b64encode(_plot(spec, stats, metric, key)).decode()
            parts.append(f"<figure><img alt='{e(metric)} vs {e(key)}' "
                         f"src='data:image/png;base64,{png}'></figure>")
    bad = [r for r in rows if r["status"] != R.OK]
    if bad:
        parts.append("<h2>Failed runs</h2><table><tr>"
                     + "".join(f"<th>{e(k)}</th>" for k in [*spec.swept, "seed", "status",
                                                            "error"]) + "</tr>")
        for r in bad:
            parts.append("<tr>" + "".join(f"<td>{_fmt(r.get(k))}</td>" for k in
                                          [*spec.swept, "seed", "status", "error"]) + "</tr>")
        parts.append("</table>")
    parts.append("<p>The full table: results.parquet, results.csv (one row per run).</p>"
                 "</body></html>\n")
    return "\n".join(parts)


def write(out, spec: Spec, rows: list[dict], outcome=None):
    from pathlib import Path

    from twin._outputs import write_text_atomic

    path = Path(out) / "summary.html"
    write_text_atomic(path, render(spec, rows, outcome))
    return path
