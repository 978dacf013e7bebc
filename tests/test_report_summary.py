"""The demo's one-screen summary reads every run's metrics.json."""

import json

from twin.report import summary


def test_summary_lists_each_run_with_its_metrics(tmp_path, capsys):
    d = tmp_path / "free-motion-none" / "report"
    d.mkdir(parents=True)
    (d / "metrics.json").write_text(json.dumps({
        "status": "completed", "closure_violation_max_m": 1e-6,
        "tracking": {"position_rms_total_m": 0.0012, "orientation_rms_deg": 0.7, "lag_ms": 18.0},
        "jumps": {"count": 0}, "branch_switches": {"count": 0}}))
    assert summary.main([str(tmp_path)]) == 0
    row = [line for line in capsys.readouterr().out.splitlines() if "free-motion-none" in line]
    assert len(row) == 1 and " 1.20 " in row[0] and " 18 " in row[0]
    assert summary.main([str(tmp_path / "nope")]) == 2


def test_summary_lists_each_run_of_an_overlay_and_a_lag_at_the_search_limit(tmp_path, capsys):
    d = tmp_path / "free-motion" / "report"
    d.mkdir(parents=True)
    run = {"status": "completed", "closure_violation_max_m": 1e-6,
           "jumps": {"count": 0}, "branch_switches": {"count": 0}}
    none = {**run, "tracking": {"position_rms_total_m": 6e-4, "orientation_rms_deg": 0.4,
                                "lag_ms": 18.0, "lag_at_search_limit": False}}
    sig = {**run, "tracking": {"position_rms_total_m": 6.8e-3, "orientation_rms_deg": 4.2,
                               "lag_ms": 200.0, "lag_at_search_limit": True,
                               "lag_search_max_ms": 200.0}}
    (d / "metrics.json").write_text(json.dumps({
        "scenario": "free-motion", "labels": ["smoothing=none", "smoothing=sigmoid"],
        "runs": [none, sig]}))
    assert summary.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    row_none = [r for r in out if "[smoothing=none]" in r]
    row_sig = [r for r in out if "[smoothing=sigmoid]" in r]
    assert len(row_none) == len(row_sig) == 1
    assert " 18 " in row_none[0] and " 0.60 " in row_none[0]
    assert " >200 " in row_sig[0] and " 6.80 " in row_sig[0]  # not "200": a lower bound
