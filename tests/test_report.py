"""The replay report (twin.report): metrics measured on short scenario logs."""

from __future__ import annotations

import argparse
import base64
import dataclasses
import json
import re

import pytest

from twin import scenarios
from twin.report import build_report
from twin.report.cli import add_parser, run
from twin.teleop.run import run_scenario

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
def sigmoid_metrics(tmp_path_factory):
    log = _log(tmp_path_factory, "free-motion", ["smoothing=sigmoid"], 2.0, "sigmoid")
    return build_report(log, tmp_path_factory.mktemp("sigmoid_report"))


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
def contact_metrics(tmp_path_factory):
    log = _log(tmp_path_factory, "contact", ["approach=0.6", "hold=0.3"], 1.6, "contact")
    return build_report(log, tmp_path_factory.mktemp("contact_report"))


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


def test_html_and_metrics_json(free_report):
    m, out = free_report
    page = (out / "report.html").read_text(encoding="utf-8")
    uris = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(uris) >= 3
    assert all(base64.b64decode(u)[:8] == b"\x89PNG\r\n\x1a\n" for u in uris)
    assert not re.search(r"(src|href)=['\"](?!data:)", page)  # self-contained
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(m))


def _cli(argv):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    add_parser(sub)
    return run(p.parse_args(argv))


def test_cli_writes_report(free_log, tmp_path, capsys):
    assert _cli(["report", str(free_log), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "report.html").is_file()
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["scenario"] == "free-motion"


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

#: The golden logs' scenarios and overrides (tests/golden/record.py).
GOLDEN_CASES = {
    "free-motion-none": ("free-motion", ["duration=2.0"]),
    "force-feedback": ("force-feedback", ["duration=2.0", "ramp=0.3", "hold=0.2", "rest=0.1"]),
    "contact": ("contact", ["duration=2.0", "approach=0.8", "hold=0.3"]),
}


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


@pytest.mark.parametrize("case", list(GOLDEN_CASES))
def test_metrics_of_a_format_2_log_are_those_of_the_rows_it_holds(case, tmp_path):
    """The report reads the tick blocks through read_run: the metrics of a log written from a
    golden's rows are exactly the metrics computed from the golden's arrays themselves."""
    import numpy as np

    from twin.log import RunLogger
    from twin.log.golden import load_golden, rows_from_arrays
    from twin.report import metrics

    name, sets = GOLDEN_CASES[case]
    arrays = load_golden(case)
    meta = {"scenario": name, "seed": 0, "parameters": scenarios.parameters(name, sets)}
    rows = rows_from_arrays(arrays)
    events = [tuple(e) for e in json.loads(str(arrays["events"]))]
    path = tmp_path / f"{case}.mcap"
    with RunLogger(path, meta) as log:
        for s in range(0, len(rows), 50):
            b = rows[s:s + 50]
            log.write_block(b, [e for e in events if b[0, 0] <= e[0] <= b[-1, 0]])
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
    assert str(old) in err and "log format 1" in err and "log format 2 only" in err
    assert not (tmp_path / "r" / "report.html").exists()
