"""``twin sweep``: the spec's validation, the design samplers, and sweeps on Ray: the same
table on 1 and 2 workers, a failed run's row, resume, Ctrl-C, and a cluster by address.

The Ray tests share one local Ray instance (2 CPUs, no dashboard) started by a fixture and
shut down after them; runs are 0.3-0.5 s simulated.  The cluster test starts its own head
with ``ray start --head`` on 127.0.0.1 (marker ``cluster``: ``-m 'not cluster'`` skips it).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.sweep import results as R
from twin.sweep.spec import EXAMPLES, MAX_RUNS, SpecError, load_spec, parse_spec

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
# under pytest-xdist (`make test` runs two processes) every test of this file runs in one of
# them (`--dist loadgroup`): one Ray instance at a time, the module's fixture shared
pytestmark = pytest.mark.xdist_group("ray")
FAIL_VALUE = 0.0123  # amp_x of the runs made to fail (runner.TEST_FAIL_ENV)
CRASH_VALUE = 0.0124  # amp_x of the runs whose worker exits

MINIMAL = """
scenario = "free-motion"
seeds = [0, 1]
metrics = ["tracking.position_rms_total_m"]
keep_logs = false
[set]
duration = 1.0
[grid]
position_scale = [0.5, 1.0]
"""


def _spec(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return load_spec(p)


def _raw(**kw):
    raw = {"scenario": "free-motion", "seeds": [0], "metrics": ["ticks"], "set": {"duration": 0.3}}
    raw.update(kw)
    return raw


# -- the spec -------------------------------------------------------------------------------
def test_the_issues_minimal_spec_expands_to_points_times_seeds(tmp_path):
    s = _spec(tmp_path, MINIMAL)
    assert (s.scenario, s.seeds, s.swept, s.design) == ("free-motion", [0, 1],
                                                         ["position_scale"], "grid")
    runs = s.runs("code")
    assert [(r.point["position_scale"], r.seed) for r in runs] == [
        (0.5, 0), (0.5, 1), (1.0, 0), (1.0, 1)]
    assert all(r.params["duration"] == 1.0 for r in runs)
    assert len({r.run_id for r in runs}) == 4
    # the id is a function of parameters, seed and code version only
    assert [r.run_id for r in s.runs("code")] == [r.run_id for r in runs]
    assert runs[0].run_id != s.runs("other code")[0].run_id
    assert R.columns(s) == ["position_scale", "duration", "seed", "status",
                            "tracking.position_rms_total_m", "wall_s", "worker", "error", "run"]


@pytest.mark.parametrize("change, words", [
    ({"bogus": 1}, ["unknown key 'bogus'"]),
    ({"scenario": "nope"}, ["scenario", "'nope'"]),
    ({"seeds": []}, ["seeds"]),
    ({"seeds": [0, 0]}, ["seeds", "repeated"]),
    ({"seeds": [-1]}, ["seeds", "-1"]),
    ({"metrics": ["nonsense.x"]}, ["'nonsense'", "not a field"]),
    ({"metrics": ["status"]}, ["'status'", "column"]),
    ({"metrics": ["tracking..x"]}, ["dotted path"]),
    ({"keep_logs": "yes"}, ["keep_logs"]),
    ({"set": {"duration": 0.0}}, ["duration", "outside"]),
    ({"set": {"seed": 3}}, ["set.seed", "seeds"]),
    ({"set": {"speed": 3}}, ["set.speed", "unknown parameter"]),
    ({"grid": {"position_scale": []}}, ["grid.position_scale", "non-empty"]),
    ({"grid": {"position_scale": [1.0, 99.0]}}, ["position_scale", "99.0", "outside"]),
    ({"grid": {"smoothing": ["none", "cubic"]}}, ["smoothing", "'cubic'"]),
    ({"grid": {"duration": [0.1, 0.2]}}, ["grid.duration", "also fixed"]),
    ({"grid": {"amp_x": [0.01]}, "lhs": {"samples": 2, "ranges": {"amp_y": [0.01, 0.02]}}},
     ["only one design"]),
    ({"random": {"ranges": {"amp_x": [0.01, 0.02]}}}, ["random", "samples"]),
    ({"random": {"samples": 0, "ranges": {"amp_x": [0.01, 0.02]}}}, ["random.samples"]),
    ({"lhs": {"samples": 4, "ranges": {"amp_x": [0.02, 0.01]}}}, ["lhs.ranges.amp_x", "lo < hi"]),
    ({"lhs": {"samples": 4, "ranges": {"amp_x": [0.01, 9.0]}}}, ["amp_x", "outside"]),
    ({"lhs": {"samples": 4, "ranges": {"amp_x": 0.01}}}, ["lhs.ranges.amp_x", "[lo, hi]"]),
    ({"lhs": {"samples": 4, "step": 1, "ranges": {"amp_x": [0.01, 0.02]}}}, ["'step'"]),
    ({"objective": {"metric": "ticks", "goal": "best"}}, ["objective.goal"]),
    ({"objective": {"metric": "tracking.lag_ms"}}, ["objective.metric", "not one of"]),
])
def test_bad_specs_are_one_line_naming_the_key(change, words):
    with pytest.raises(SpecError) as e:
        parse_spec(_raw(**change), "bad.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg
    assert SpecError.exit_code == 2


def test_a_grid_too_big_is_refused_before_it_is_expanded():
    grid = {k: [0.01 + 0.001 * i for i in range(10)] for k in ("amp_x", "amp_y", "amp_z")}
    grid["amp_rot_deg"] = [1.0 + i for i in range(10)]
    grid["peak_speed"] = [0.01 + 0.01 * i for i in range(10)]
    with pytest.raises(SpecError, match=f"200000 runs .* exceed the limit of {MAX_RUNS}"):
        parse_spec(_raw(grid=grid, seeds=[0, 1]), "big.toml")  # 10**5 points x 2 seeds


def test_unreadable_spec_files_are_spec_errors(tmp_path):
    with pytest.raises(SpecError, match="does not exist"):
        load_spec(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("scenario = \n")
    with pytest.raises(SpecError, match="bad.toml"):
        load_spec(tmp_path / "bad.toml")


def test_random_and_lhs_designs_are_seeded_and_in_range():
    ranges = {"amp_x": [0.01, 0.05], "smoothing": ["none", "sigmoid"], "feedback": [True, False]}
    a = parse_spec(_raw(lhs={"samples": 10, "seed": 7, "ranges": ranges}))
    b = parse_spec(_raw(lhs={"samples": 10, "seed": 7, "ranges": ranges}))
    c = parse_spec(_raw(lhs={"samples": 10, "seed": 8, "ranges": ranges}))
    assert a.points == b.points != c.points
    xs = sorted(p["amp_x"] for p in a.points)
    # a Latin hypercube: one sample in each tenth of the range
    assert [int((x - 0.01) / 0.004) for x in xs] == list(range(10))
    assert {p["smoothing"] for p in a.points} == {"none", "sigmoid"}
    assert sum(p["feedback"] for p in a.points) == 5  # 10 strata over 2 choices
    r = parse_spec(_raw(random={"samples": 50, "seed": 1, "ranges": {"amp_x": [0.01, 0.05]}}))
    assert len(r.points) == 50 and all(0.01 <= p["amp_x"] <= 0.05 for p in r.points)
    assert len({p["amp_x"] for p in r.points}) == 50


def test_metric_paths_resolve_in_the_summary_then_the_report():
    summary = {"ticks": 300, "closure_violation_max_m": 1e-9, "faults": []}
    report = {"closure_violation_max_m": 2e-9, "tracking": {"position_rms_m": {"x": 0.5}}}
    assert R.metric_value("ticks", summary, report) == 300
    assert R.metric_value("closure_violation_max_m", summary, report) == 1e-9
    assert R.metric_value("report.closure_violation_max_m", summary, report) == 2e-9
    assert R.metric_value("tracking.position_rms_m.x", summary, report) == 0.5
    assert R.metric_value("tracking.position_rms_m.y", summary, report) is R.MISSING
    assert R.metric_value("tracking.position_rms_m.x", summary, None) is R.MISSING


def test_the_examples_load_and_are_package_data():
    names = sorted(p.name for p in EXAMPLES.glob("*.toml"))
    assert len(names) >= 2
    for n in names:
        s = load_spec(EXAMPLES / n)
        assert s.swept and s.objective is not None
    assert load_spec(Path(names[0]).stem).path == EXAMPLES / names[0]  # by name
    text = (ROOT / "pyproject.toml").read_text()
    assert '"sweeps/*.toml"' in text


def _cli(*args, env=None, timeout=120):
    return subprocess.run([PY, "-m", "twin.sweep.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


@pytest.mark.parametrize("args, words", [
    (["missing.toml"], ["'missing.toml' does not exist"]),
    (["--workers", "0", "MINIMAL"], ["--workers", "outside"]),
    (["--workers", "two", "MINIMAL"], ["--workers", "'two'"]),
    (["--address", "nohost", "MINIMAL"], ["--address", "HOST:PORT"]),
    (["--out", "/proc/x", "MINIMAL"], ["--out"]),
])
def test_cli_bad_input_exit_2_one_line(tmp_path, args, words):
    spec = tmp_path / "m.toml"
    spec.write_text(MINIMAL)
    args = [str(spec) if a == "MINIMAL" else a for a in args]
    p = _cli(*args, "--quiet")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twin sweep: ")
    for w in words:
        assert w in lines[0]


def test_twin_help_does_not_import_ray():
    code = ("import sys, argparse; from twin.sweep.cli import add_parser; "
            "p = argparse.ArgumentParser(); add_parser(p.add_subparsers()); "
            "print(sorted(m for m in ('ray', 'pyarrow', 'numba', 'mujoco') if m in sys.modules))")
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# -- sweeps on Ray --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_local():
    """One local Ray instance (2 CPUs) for the module; the failure hook is set before it
    starts so that its workers inherit it."""
    os.environ[R_FAIL_ENV()] = f"amp_x={FAIL_VALUE},amp_x={CRASH_VALUE}!"
    from twin.sweep.runner import _connect, warm_kernels

    warm_kernels("free-motion", _defaults("free-motion"))
    ray, n, started = _connect(None, 2)
    assert n == 2 and started
    yield ray
    ray.shutdown()
    os.environ.pop(R_FAIL_ENV(), None)


def R_FAIL_ENV():  # noqa: N802 - a constant, looked up late
    from twin.sweep.runner import TEST_FAIL_ENV

    return TEST_FAIL_ENV


def _defaults(name):
    from twin import scenarios

    return scenarios.parameters(name)


DET = """
scenario = "free-motion"
seeds = [0, 1]
metrics = ["tracking.position_rms_total_m", "tracking.position_max_m", "ticks",
           "closure_violation_max_m", "summary.master_final_speed_rad_s"]
objective = { metric = "tracking.position_rms_total_m", goal = "min" }
[set]
duration = 0.5
[grid]
position_scale = [0.5, 1.0]
smoothing = ["none", "sigmoid"]
"""


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in rows]


def test_one_and_two_workers_give_the_same_table(ray_local, tmp_path):
    from twin.sweep.runner import run_sweep

    s = _spec(tmp_path, DET)
    one = run_sweep(s, tmp_path / "w1", workers=1)
    two = run_sweep(s, tmp_path / "w2", workers=2)
    assert (one.workers, two.workers) == (1, 2)
    t1 = R.read_table(tmp_path / "w1" / "results.parquet")
    t2 = R.read_table(tmp_path / "w2" / "results.parquet")
    assert len(t1) == 8 and all(r["status"] == "completed" for r in t1)
    assert _strip(t1) == _strip(t2)
    assert all(isinstance(r["tracking.position_rms_total_m"], float) for r in t1)
    assert len({r["worker"] for r in t1}) == 1 and len({r["worker"] for r in t2}) == 2
    # the table's order is the spec's, not the order of completion
    assert [(r["position_scale"], r["smoothing"], r["seed"]) for r in t2] == [
        (p, sm, sd) for p in (0.5, 1.0) for sm in ("none", "sigmoid") for sd in (0, 1)]
    # the CSV holds the same rows
    csv_rows = (tmp_path / "w2" / "results.csv").read_text().strip().splitlines()
    assert len(csv_rows) == 9 and csv_rows[0].split(",")[:3] == ["position_scale", "smoothing",
                                                                 "duration"]
    # two workers ran at once: runs of different workers overlap in time (their wall
    # time is the benchmark's business, benchmarks/sweep.py: a timed assertion here would
    # fail whenever other work shares the cores)
    assert len(two.spans) == 8 and len({w for w, _, _ in two.spans}) == 2
    overlap = max(min(e1, e2) - max(s1, s2) for w1, s1, e1 in two.spans
                  for w2, s2, e2 in two.spans if w1 != w2)
    assert overlap > 0.5 * min(e - s for _, s, e in two.spans), two.spans
    assert all(e1 <= s2 or e2 <= s1 for w1, s1, e1 in one.spans for w2, s2, e2 in one.spans
               if (s1, e1) != (s2, e2))  # one worker: one run at a time
    # each run's folder: summary (with every field the spec knows of), metrics, record
    d = tmp_path / "w1" / "runs" / t1[0]["run"]
    summary = json.loads((d / "summary.json").read_text())
    from twin.sweep.spec import SUMMARY_FIELDS

    assert tuple(summary) == SUMMARY_FIELDS
    assert (d / "metrics.json").is_file() and not list(d.glob("*.mcap"))
    assert json.loads((d / "result.json").read_text())["status"] == "completed"
    # the summary page: one plot per metric and swept key, and the best point
    from twin.sweep import html

    page = html.write(tmp_path / "w1", s, one.rows, one).read_text()
    assert page.count("data:image/png;base64,") == 5 * 2
    best = html.best_point(s, one.rows)
    assert best["point"]["position_scale"] == 0.5 and best["n"] == 2


def test_a_failed_run_is_a_row_and_the_others_go_on(ray_local, tmp_path):
    from twin.sweep.runner import run_sweep

    s = _spec(tmp_path, f"""
scenario = "free-motion"
seeds = [0]
metrics = ["tracking.position_rms_total_m"]
[set]
duration = 0.3
[grid]
amp_x = [0.02, {FAIL_VALUE}, {CRASH_VALUE}, 0.03]
""")
    oc = run_sweep(s, tmp_path / "out", workers=2)
    rows = R.read_table(tmp_path / "out" / "results.parquet")
    assert [r["status"] for r in rows] == ["completed", "error", "error", "completed"]
    assert f"amp_x={FAIL_VALUE} fails" in rows[1]["error"]
    assert rows[1]["tracking.position_rms_total_m"] is None
    assert "worker died" in rows[2]["error"]
    assert rows[0]["tracking.position_rms_total_m"] > 0 and rows[3]["error"] is None
    assert oc.failed == 2
    # --resume runs the failed ones again and keeps the completed ones
    again = run_sweep(s, tmp_path / "out", workers=2, resume=True)
    assert (again.reused, again.ran) == (2, 2)


def test_resume_reuses_finished_runs(ray_local, tmp_path):
    from twin.sweep.runner import run_sweep

    text = """
scenario = "free-motion"
seeds = [3]
metrics = ["tracking.position_rms_total_m", "ticks"]
keep_logs = KEEP
[set]
duration = 0.3
[grid]
amp_y = VALUES
"""
    s = _spec(tmp_path, text.replace("KEEP", "true").replace("VALUES", "[0.01, 0.02]"))
    first = run_sweep(s, tmp_path / "out", workers=2)
    assert (first.ran, first.reused) == (2, 0)
    logs = sorted((tmp_path / "out" / "runs").glob("*/free-motion.mcap"))
    assert len(logs) == 2
    from twin.log import read_run

    assert read_run(logs[0], topics=[]).metadata["scenario"]["seed"] == 3
    s2 = _spec(tmp_path, text.replace("KEEP", "true").replace("VALUES", "[0.01, 0.02, 0.03]"))
    second = run_sweep(s2, tmp_path / "out", workers=2, resume=True)
    assert (second.ran, second.reused) == (1, 2)
    assert _strip(second.rows[:2]) == _strip(first.rows)
    assert [r["wall_s"] for r in second.rows[:2]] == [r["wall_s"] for r in first.rows]
    assert len(R.read_table(tmp_path / "out" / "results.parquet")) == 3
    # all there: nothing runs, Ray is not even started
    third = run_sweep(s2, tmp_path / "out", resume=True)
    assert (third.ran, third.reused, third.workers) == (0, 3, 0)
    # without --resume everything runs again
    fourth = run_sweep(s2, tmp_path / "out", workers=2)
    assert (fourth.ran, fourth.reused) == (3, 0)


def test_ctrl_c_stops_the_workers_and_leaves_the_table(tmp_path):
    spec = tmp_path / "long.toml"
    spec.write_text("""
scenario = "free-motion"
seeds = [0, 1, 2, 3, 4, 5]
metrics = ["ticks"]
[set]
duration = 3.0
""")
    out = tmp_path / "out"
    p = subprocess.Popen([PY, "-m", "twin.sweep.cli", str(spec), "--out", str(out),
                          "--workers", "1", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and not list(out.glob("runs/*/result.json")):
        time.sleep(0.1)
    assert list(out.glob("runs/*/result.json")), "no run finished in 90 s"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted" in err.strip().splitlines()[-1]
    rows = R.read_table(out / "results.parquet")
    assert 1 <= len(rows) < 6 and all(r["status"] == "completed" for r in rows)
    assert (out / "summary.html").is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.cluster
def test_a_local_cluster_by_address(tmp_path):
    """``ray start --head`` on 127.0.0.1, the same sweep through ``--address``, then the
    head stopped (``--block``: terminating it stops what it started, and nothing else)."""
    ray_bin = Path(PY).with_name("ray")
    port = _free_port()
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    head = subprocess.Popen([str(ray_bin), "start", "--head", "--block", f"--port={port}",
                             "--node-ip-address=127.0.0.1", "--num-cpus=2",
                             "--include-dashboard=false", "--disable-usage-stats"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        spec = tmp_path / "c.toml"
        spec.write_text(MINIMAL.replace("duration = 1.0", "duration = 0.3"))
        out = tmp_path / "out"
        deadline = time.monotonic() + 60
        while True:  # the head takes a few seconds to listen
            p = _cli(str(spec), "--out", str(out), "--address", f"127.0.0.1:{port}",
                     "--quiet", env=env)
            if p.returncode == 0 or time.monotonic() > deadline or head.poll() is not None:
                break
            time.sleep(1)
        assert p.returncode == 0, p.stderr
        assert "on 2 worker(s)" in p.stdout
        rows = R.read_table(out / "results.parquet")
        assert [r["status"] for r in rows] == ["completed"] * 4
        assert rows[0]["tracking.position_rms_total_m"] > 0
    finally:
        # the leader alone: it stops what it started in about 2 s, where a SIGTERM to every
        # process of the group has each stop on its own and takes 40 s (timeouts inside ray)
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        try:  # anything it left behind
            os.killpg(head.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.parametrize("name", ["free-motion", "force-feedback"])
def test_metrics_in_memory_equal_the_log_s(name, tmp_path):
    """A sweep run whose log is not kept writes none: the report's metrics computed on its
    rows in memory are those of the same run's log, value for value."""
    from twin import scenarios
    from twin.report import compute_metrics
    from twin.teleop.run import RowsSink, run_scenario

    p = scenarios.parameters(name, duration=0.6, seed=4)
    s_log = run_scenario(name, p, tmp_path / "log", progress=False)
    sink = RowsSink()
    s_mem = run_scenario(name, p, tmp_path / "mem", progress=False, sink=sink)
    assert s_mem["log"] is None and not (tmp_path / "mem" / f"{name}.mcap").exists()
    from_log, in_mem = compute_metrics(s_log["log"]), compute_metrics(sink.run())
    assert from_log.pop("source") == s_log["log"] and in_mem.pop("source") == "<memory>"
    assert json.dumps(in_mem, sort_keys=True) == json.dumps(from_log, sort_keys=True)
    timing = {"wall_time_s", "real_time_factor", "controller_time_us", "log"}
    assert {k: v for k, v in s_mem.items() if k not in timing} == \
        {k: v for k, v in s_log.items() if k not in timing}



def test_ray_leaves_this_processs_signal_handlers_as_they_were():
    """ray.init installs a SIGTERM handler of its own (exit code 15) that outlives
    ray.shutdown; the sweep puts the process's handlers back."""
    import signal

    from twin.sweep.runner import _connect

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    ray, _, started = _connect(None, 1)
    try:
        assert {s: signal.getsignal(s) for s in before} == before
    finally:
        if started:
            ray.shutdown()
    assert {s: signal.getsignal(s) for s in before} == before
