"""The replay report (twin.report): metrics measured on short scenario logs."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from twin import scenarios
from twin.report import build_report
from twin.report.cli import add_parser, run
from twin.teleop.run import run_scenario

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from record import golden_meta, write_golden_log  # noqa: E402

FF = ["ramp=0.1", "hold=0.15", "rest=0.05"]  # three pushes end at 1 + 3 * 0.4 = 2.2 s


def _log(tmp_path_factory, name, overrides, duration, tag):
    out = tmp_path_factory.mktemp(tag)
    run_scenario(name, scenarios.parameters(name, overrides, duration=duration), out,
                 progress=False)
    return out / f"{name}.mcap"


@pytest.fixture(scope="session")
def free_log(tmp_path_factory):
    return _log(tmp_path_factory, "free-motion", [], 2.0, "free")


@pytest.fixture(scope="session")
def free_report(free_log, tmp_path_factory):
    out = tmp_path_factory.mktemp("free_report")
    return build_report(free_log, out), out


@pytest.fixture(scope="session")
def sigmoid_log(tmp_path_factory):
    return _log(tmp_path_factory, "free-motion", ["smoothing=sigmoid"], 2.0, "sigmoid")


@pytest.fixture(scope="session")
def sigmoid_metrics(sigmoid_log, tmp_path_factory):
    return build_report(sigmoid_log, tmp_path_factory.mktemp("sigmoid_report"))


@pytest.fixture(scope="session")
def ff_metrics(tmp_path_factory):
    log = _log(tmp_path_factory, "force-feedback", FF, 2.2, "ff")
    return build_report(log, tmp_path_factory.mktemp("ff_report"))


@pytest.fixture(scope="session")
def ff_force_only_metrics(tmp_path_factory):
    """The same pushes with only the force rendered (moment_scale = 0): the pure-force case
    of the thesis' current pattern (§6.2)."""
    sc = scenarios.SCENARIOS["force-feedback"]

    def build(p):
        cfg, script, push = sc.build(p)
        master = dataclasses.replace(cfg.master, moment_scale=0.0)
        return dataclasses.replace(cfg, master=master), script, push

    scenarios.SCENARIOS["force-feedback"] = dataclasses.replace(sc, build=build)
    try:
        log = _log(tmp_path_factory, "force-feedback", FF, 2.2, "ff0")
    finally:
        scenarios.SCENARIOS["force-feedback"] = sc
    return build_report(log, tmp_path_factory.mktemp("ff0_report"))


@pytest.fixture(scope="session")
def contact_log(tmp_path_factory):
    return _log(tmp_path_factory, "contact", ["approach=0.6", "hold=0.3"], 1.6, "contact")


@pytest.fixture(scope="session")
def contact_metrics(contact_log, tmp_path_factory):
    return build_report(contact_log, tmp_path_factory.mktemp("contact_report"))


def test_free_motion_tracking_metrics(free_report):
    m, _ = free_report
    assert m["scenario"] == "free-motion" and m["status"] == "completed"
    tr = m["tracking"]
    assert tr["position_rms_total_m"] <= 3e-3
    assert all(v <= 3e-3 for v in tr["position_rms_m"].values())
    assert tr["orientation_rms_deg"] <= 1.5
    assert set(tr["lag_per_axis"]) >= {"x"}  # the first 5 s segment moves along x
    assert 5.0 <= tr["lag_ms"] <= 30.0
    assert m["branch_switches"]["count"] == 0
    assert m["jumps"]["count"] == 0
    assert m["closure_violation_max_m"] < 1e-4


def test_sigmoid_smoothing_tracks_worse(free_report, sigmoid_metrics):
    plain = free_report[0]["tracking"]
    sig = sigmoid_metrics["tracking"]
    assert sig["position_rms_total_m"] > 2 * plain["position_rms_total_m"]
    assert sig["lag_ms"] > plain["lag_ms"]
    assert sigmoid_metrics["jumps"]["count"] == 0


def test_force_feedback_current_pattern_force_only(ff_force_only_metrics):
    ff = ff_force_only_metrics["force_feedback"]
    assert [p["master_axis"] for p in ff["pushes"]] == ["x", "y", "z"]
    for p in ff["pushes"]:
        assert p["near_zero_over_loaded"] <= 0.05, p
        assert p["loaded_spread"] <= 0.05, p
        assert p["passed"]
    assert ff["passed"]


def test_force_feedback_current_pattern_scenario(ff_metrics):
    """The scenario as it is (moment rendered too): near-zero currents and push 2 hold; each
    five-bar's pair is equal, but the rendered moment of the offset push loads the upper and
    lower five-bars unequally on pushes 1 and 3, which the report must show as a FAIL."""
    ff = ff_metrics["force_feedback"]
    for p in ff["pushes"]:
        assert p["near_zero_over_loaded"] <= 0.05, p
        assert p["samples"] > 100
    p1, p2, p3 = ff["pushes"]
    assert p2["passed"] and p2["loaded_spread"] <= 0.05
    for p in (p1, p3):
        assert all(v <= 0.05 for v in p["pair_spread"].values()), p
        assert p["passed"] == (p["loaded_spread"] <= 0.05)
    assert ff["passed"] == all(p["passed"] for p in ff["pushes"])


def test_contact_metrics(contact_metrics):
    c = contact_metrics["contact"]
    assert 0.0 < c["penetration_m"] <= 2e-3
    assert c["contact_samples"] > 100
    assert c["rendered_over_sensed"] == pytest.approx(0.023, rel=0.2)
    assert c["force_scale"] == pytest.approx(0.023)
    assert c["master_stable"]


def test_html_is_self_contained_with_formatted_tables(free_report):
    from html.parser import HTMLParser

    m, out = free_report
    page = (out / "report.html").read_text(encoding="utf-8")

    class Links(HTMLParser):
        def __init__(self):
            super().__init__()
            self.external, self.scripts, self.text = [], 0, []

        def handle_starttag(self, tag, attrs):
            self.scripts += tag == "script"
            self.external += [v for k, v in attrs if k in ("src", "href")
                              and v and not v.startswith(("data:", "#"))]

        def handle_data(self, data):
            if self.lasttag != "script":
                self.text.append(data)

    p = Links()
    p.feed(page)
    assert p.external == []  # no file, script, style or font fetched at view time
    assert page.count("Plotly.newPlot(") >= 6  # the six free-motion figures at least
    from plotly.offline import get_plotlyjs

    assert page.count(get_plotlyjs()[:500]) == 1  # plotly.js inlined once
    text = " ".join(p.text)
    assert not re.search(r"\d\.\d{7,}", text)  # no 17-digit floats in the tables
    pos = m["tracking"]["position_rms_total_m"] * 1e3
    assert f"{pos:.2f} mm" in text  # mm, two decimals
    assert "excluded from every metric" in text
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(m))


def test_pose_ref_splits_the_smoothing_lag_from_the_controller_lag(free_report,
                                                                    sigmoid_metrics):
    plain, sig = free_report[0]["tracking"], sigmoid_metrics["tracking"]
    # no smoothing: pose_ref is the set-point itself, the whole lag is the PD's
    assert plain["lag_smoothing"]["lag_ms"] <= 1.0
    assert plain["lag_controller"]["lag_ms"] == pytest.approx(plain["lag_ms"], abs=1.0)
    # sigmoid: the 0.2 s blend dominates; the PD behind its reference lags as before
    assert sig["lag_smoothing"]["lag_ms"] > 5 * sig["lag_controller"]["lag_ms"]
    assert sig["lag_controller"]["lag_ms"] == pytest.approx(
        plain["lag_controller"]["lag_ms"], abs=5.0)


def test_a_lag_at_the_search_limit_is_flagged_and_printed_as_such(sigmoid_metrics,
                                                                   tmp_path):
    from twin.report import tables

    tr = sigmoid_metrics["tracking"]
    limit = tr["lag_search_max_ms"]
    hit = [v for v in tr["lag_per_axis"].values() if v["at_search_limit"]]
    assert hit and all(v["lag_ms"] == pytest.approx(limit) for v in hit)
    assert tr["lag_at_search_limit"] == (tr["lag_ms"] >= limit - 1e-6)
    assert tables.lag({"lag_ms": limit, "at_search_limit": True}, limit).startswith("> 200 ms")
    assert tables.lag({"lag_ms": 18.0, "at_search_limit": False}, limit) == "18 ms"


def test_untared_ft_samples_are_left_out_of_the_metrics(contact_log):
    """Before the tare the sensor reads the tool's weight (the tool body of
    models/crs_a465.xml plus the 0.2 N bias); those samples are in no metric."""
    from twin.log import read_run
    from twin.report import metrics
    from twin.report.tare import FT_TARED_EVENT as REPORTED
    from twin.report.tare import TARE_AT_DEFAULT
    from twin.teleop.loop import FT_TARED_EVENT, LoopConfig

    assert TARE_AT_DEFAULT == LoopConfig().tare_at and REPORTED == FT_TARED_EVENT
    run = read_run(contact_log)
    m, _ = metrics.compute(run)
    tare = m["ft_tare"]
    ft = run.series("/slave/wrench")
    dt = float(ft["t"][1] - ft["t"][0])
    assert tare["t_s"] == pytest.approx(LoopConfig().tare_at + 100 * dt)
    # from the loop's event, the first tared sample (a log without it: the default)
    (ev,) = [e for e in run.events() if e[2].startswith(FT_TARED_EVENT)]
    assert tare["source"].startswith("the log's event") and tare["t_s"] == ev[0]
    assert ev[2] == f"{FT_TARED_EVENT} (100 samples)" and tare["samples"] == 100
    wc = run.series("/master/wrench_cmd")  # and nothing is rendered before it
    assert (wc["force"][wc["t"] < ev[0] - 1e-9] == 0).all()
    before = ft["t"] < tare["t_s"] - 1e-9
    assert tare["excluded_samples"] == int(before.sum()) > 0
    xml = (Path(__file__).parents[1] / "models" / "crs_a465.xml").read_text()
    tool_mass = float(re.search(r'<body name="tool">\s*<inertial[^>]*mass="([0-9.]+)"',
                                xml).group(1))
    weight = tool_mass * 9.81
    assert tare["untared_force_mean_N"] == pytest.approx(weight, abs=LoopConfig().ft_bias * 2)
    # the tare takes the weight (and bias) off: the reading steps by about that much
    k = int(before.sum())
    step = ft["force"][k - 10:k].mean(axis=0) - ft["force"][k:k + 10].mean(axis=0)
    assert np.linalg.norm(step) == pytest.approx(weight, abs=0.5)  # inertia of the descent
    # the contact mean over the tared samples only: recomputed here from the log
    wc = run.series("/master/wrench_cmd")
    f = np.linalg.norm(ft["force"][~before], axis=1)
    assert np.array_equal(wc["t"], ft["t"])
    c = m["contact"]
    assert c["sensed_force_mean_N"] == pytest.approx(f[f > 2.0].mean(), rel=1e-12)
    assert c["contact_samples"] == int((f > 2.0).sum())


def test_sensor_to_master_mapping_is_the_codes_and_the_logs(ff_metrics):
    from twin.controllers.mapping import Q_READY, R_MAP_DEFAULT
    from twin.kinematics import CrsA465
    from twin.report import axes

    amap = ff_metrics["force_feedback"]["sensor_to_master"]
    # at the ready pose, sensor axes = {6}: R_map^T R_0_6
    want = axes.signed_permutation(R_MAP_DEFAULT.T @ CrsA465().forward(Q_READY)[:3, :3])
    assert np.array_equal(np.array(amap["permutation"]), want)
    assert amap["text"] == axes.describe(want)
    assert amap["fitted_vs_formula_deg"] < 2.0  # the log's rendered force agrees
    assert amap["fitted_scale"] == pytest.approx(0.023, rel=0.02)  # force_scale
    peak = scenarios.parameters("force-feedback", FF)["peak_force"]
    for p in ff_metrics["force_feedback"]["pushes"]:
        i = "xyz".index(p["master_axis"])
        j = int(np.argmax(np.abs(want[i])))
        assert p["sensor_axis"] == f"{'+' if want[i, j] > 0 else '-'}F{'xyz'[j]}"
        # the push reads along that sensor axis, with that sign, at the peak force
        assert want[i, j] * p["sensed_force_N"][j] == pytest.approx(peak, rel=0.1)
        assert p["mean_current_A"] is not None  # signed currents, for the bar chart


def test_contact_figure_is_scaled_to_the_penetration(contact_log, contact_metrics):
    from twin.log import read_run
    from twin.report import figures_force
    from twin.report.metrics import _ft, _series

    run = read_run(contact_log)
    c = contact_metrics["contact"]
    figs = figures_force.contact(_series(run, "/slave/pose"), _series(run, "/slave/pose_cmd"),
                                 _series(run, "/slave/pose_ref"), c,
                                 _ft(run, contact_metrics["ft_tare"]),
                                 _series(run, "/master/wrench_cmd"), 0.15)
    lo, hi = figs[0][1].layout.yaxis2.range  # um, the contact panel
    pen_um = c["penetration_m"] * 1e6
    assert lo < -pen_um and hi > 0  # the penetration is in view...
    assert hi - lo < 5 * pen_um  # ...and fills the axis (not the 85 mm travel)
    from twin.controllers.mapping import Q_READY
    from twin.kinematics import CrsA465

    travel_mm = (CrsA465().forward(Q_READY)[2, 3] - c["table_height_m"]) * 1e3
    assert hi - lo < 0.1 * travel_mm * 1e3  # um


def _cli(argv):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    add_parser(sub)
    return run(p.parse_args(argv))


def test_cli_writes_report(free_log, tmp_path, capsys):
    assert _cli(["report", str(free_log), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "report.html").is_file()
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["scenario"] == "free-motion"


def test_cli_overlays_two_runs_of_one_scenario(free_log, sigmoid_log, tmp_path, capsys):
    assert _cli(["report", str(free_log), str(sigmoid_log), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "[smoothing=none]" in out and "[smoothing=sigmoid]" in out and "> 200 ms" in out
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["labels"] == ["smoothing=none", "smoothing=sigmoid"]
    assert [r["parameters"]["smoothing"] for r in m["runs"]] == ["none", "sigmoid"]
    page = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert page.count("[smoothing=sigmoid]") >= 6  # in every free-motion figure


def test_cli_refuses_an_overlay_of_two_scenarios(free_log, contact_log, tmp_path, capsys):
    assert _cli(["report", str(free_log), str(contact_log), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "one scenario" in err and "'contact'" in err
    assert not (tmp_path / "r" / "report.html").exists()


@pytest.mark.parametrize("case", ["missing", "not_mcap", "unwritable"])
def test_cli_bad_input_exit_2(case, free_log, tmp_path, capsys):
    run_arg, out = str(free_log), str(tmp_path / "out")
    if case == "missing":
        run_arg = str(tmp_path / "nope.mcap")
    elif case == "not_mcap":
        (tmp_path / "x.mcap").write_text("hello")
        run_arg = str(tmp_path / "x.mcap")
    else:
        (tmp_path / "file").write_text("")
        out = str(tmp_path / "file" / "sub")
    assert _cli(["report", run_arg, "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert ("--out" if case == "unwritable" else "RUN") in err


def test_cli_out_is_required(free_log, capsys):
    with pytest.raises(SystemExit) as exc:
        _cli(["report", str(free_log)])
    assert exc.value.code == 2


# ---------------------------------------------------------------------- log format 2 input

#: The golden cases the report is checked on (tests/golden/record.py's CASES).
GOLDEN_CASES = ["free-motion-none", "force-feedback", "contact"]


class _ArrayRun:
    """What the report reads of a run, straight from a golden's arrays (no log file)."""

    def __init__(self, arrays, meta):
        self._a = arrays
        self.topics = sorted({k.split("|")[0] for k in arrays if "|" in k} - {"/tf"})
        self.metadata = {"scenario": meta, "run_end": {"status": "completed"}}
        self.status, self.complete = "completed", True
        t = arrays["/master/joint_state|t"]
        self.t_start, self.t_end = float(t[0]), float(t[-1])

    def series(self, topic):
        return {k.split("|")[1]: v for k, v in self._a.items() if k.startswith(topic + "|")}

    def events(self):
        return [tuple(e) for e in json.loads(str(self._a["events"]))]


@pytest.mark.parametrize("case", GOLDEN_CASES)
def test_metrics_of_a_format_2_log_are_those_of_the_rows_it_holds(case, tmp_path):
    """The report reads the tick blocks through read_run: the metrics of a log written from a
    golden's rows are exactly the metrics computed from the golden's arrays themselves."""
    import numpy as np

    from twin.log.golden import load_golden
    from twin.report import metrics

    path = write_golden_log(case, tmp_path / f"{case}.mcap")
    arrays, meta = load_golden(case), golden_meta(case)
    got = build_report(path, tmp_path / "report")
    assert got.pop("source") == str(path)
    want, _ = metrics.compute(_ArrayRun(arrays, meta))
    assert json.loads(json.dumps(got)) == json.loads(json.dumps(want, allow_nan=False))
    assert got["complete"] and got["status"] == "completed"
    assert np.isfinite(got["closure_violation_max_m"])


def test_cli_refuses_a_format_1_log_in_one_line(tmp_path, capsys):
    from mcap.writer import Writer

    old = tmp_path / "old.mcap"
    with open(old, "wb") as f:  # what log format 1 wrote: JSON channels, log_format "1"
        w = Writer(f)
        w.start()
        sid = w.register_schema("twin.Closure", "jsonschema", b'{"type":"object"}')
        cid = w.register_channel("/closure", "json", sid)
        w.add_metadata("scenario", {"log_format": '"1"', "scenario": "idle"})
        w.add_message(cid, 0, b'{"violation_max":0.0}', 0)
        w.finish()
    assert _cli(["report", str(old), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("twin report: RUN:")
    assert str(old) in err and "log format 1" in err and "log format 2, 3, 4 or 5 only" in err
    assert not (tmp_path / "r" / "report.html").exists()


def test_a_run_that_ends_before_its_pushes_is_not_evaluated(tmp_path_factory, capsys):
    """A force-feedback run shorter than its first push: each push and the pattern are "not
    evaluated" (None), not a failure; the page and the one-screen summary say so."""
    from twin.report import summary

    log = _log(tmp_path_factory, "force-feedback", [], 0.5, "short_ff")
    out = log.parent / "report"
    m = build_report(log, out)
    ff = m["force_feedback"]
    assert ff["passed"] is None and all(p["passed"] is None for p in ff["pushes"])
    assert "not evaluated" in (out / "report.html").read_text()
    summary.main([str(log.parent.parent)])
    assert "x: not evaluated" in capsys.readouterr().out
