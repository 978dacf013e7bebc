"""One-screen summary of the reports under a directory (``python -m twin.report.summary DIR``):
what ``make demo`` prints at its end, read from each run's ``report/metrics.json``."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _fmt(v, scale=1.0, spec=".2f"):
    return "-" if v is None else format(v * scale, spec)


def lines(root: Path) -> list[str]:
    out = [f"{'run':26s} {'status':10s} {'pos RMS':>8s} {'ori RMS':>8s} {'lag':>6s} "
           f"{'jumps':>5s} {'branch':>6s} {'closure':>9s}  scenario metrics",
           f"{'':26s} {'':10s} {'mm':>8s} {'deg':>8s} {'ms':>6s} {'':>5s} {'':>6s} {'m':>9s}"]
    for f in sorted(root.glob("*/report/metrics.json")):
        top = json.loads(f.read_text())
        # an overlay's metrics.json holds its runs under "runs", one line each
        for label, m in zip(top.get("labels", [""]), top.get("runs", [top]), strict=True):
            name = f.parent.parent.name + (f" [{label}]" if label else "")
            out.append(_line(name, m))
    return out


def _lag(tr: dict) -> str:
    if tr.get("lag_at_search_limit"):
        return f">{tr.get('lag_search_max_ms', 200):.0f}"
    return _fmt(tr.get("lag_ms"), 1, ".0f")


def _line(name: str, m: dict) -> str:
    """One row of the table: a run's metrics."""
    tr = m.get("tracking") or {}
    extra = ""
    if "force_feedback" in m:
        ff = m["force_feedback"]["pushes"]
        extra = "pushes " + ", ".join(
            f"{p['master_axis']}: not evaluated" if p["passed"] is None else
            f"{p['master_axis']}: {'pass' if p['passed'] else 'FAIL'} "
            f"(near-zero {100 * p['near_zero_over_loaded']:.1f}%, "
            f"spread {100 * p['loaded_spread']:.1f}%)" for p in ff)
    if "contact" in m:
        c = m["contact"]
        extra = (f"penetration {1000 * c['penetration_m']:.2f} mm, sensed "
                 f"{c['sensed_force_mean_N']:.1f} N, rendered/sensed "
                 f"{c['rendered_over_sensed']:.4f}, stable {c['master_stable']}")
    jumps = m.get("jumps", {})
    branch = m.get("branch_switches", {})
    return (
        f"{name:26s} {m.get('status', '?'):10s} "
        f"{_fmt(tr.get('position_rms_total_m'), 1000):>8s} "
        f"{_fmt(tr.get('orientation_rms_deg')):>8s} {_lag(tr):>6s} "
        f"{str(jumps.get('count', jumps) if isinstance(jumps, dict) else jumps):>5s} "
        f"{str(branch.get('count', branch) if isinstance(branch, dict) else branch):>6s} "
        f"{_fmt(m.get('closure_violation_max_m'), 1, '.1e'):>9s}  {extra}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0] if argv else "renders")
    if not root.is_dir():
        print(f"summary: {root}: no such directory", file=sys.stderr)
        return 2
    print("\n".join(lines(root)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
