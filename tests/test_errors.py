"""The error contract of every command (docs/errors.md): bad input is one line on stderr
naming the culprit and exit code 2; a runtime failure is one line and exit code 1 with no
0-byte or half-written output; Ctrl-C exits 130 and SIGTERM 143, each with one line; never a
traceback unless --debug.  In-process through ``twin.cli.main`` (fast: nothing here compiles
or runs the simulation loop) and, for signals, as subprocesses."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin import check, cli
from twin.sim.models import ModelError, load_model

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def call(argv, capsys):
    """(exit code, stderr lines) of ``twin ARGV`` in-process."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def assert_one_line(err, culprit):
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    assert culprit in err[0], (culprit, err[0])


# -- bad input: exit 2, one line naming it ---------------------------------------------------
BAD_INPUT = [
    ([], "a command is required"),
    (["nosuch"], "nosuch"),
    (["run"], "scenario name"),
    (["run", "nosuch"], "'nosuch'"),
    (["run", "idle", "--set", "foo"], "--set"),
    (["run", "idle", "--set", "nosuch=1"], "nosuch"),
    (["run", "idle", "--set", "release_at=abc"], "release_at"),
    (["run", "idle", "--set", "release_at=nan"], "release_at"),
    (["run", "idle", "--set", "offset_x=5"], "offset_x"),
    (["run", "idle", "--set", "feedback=maybe"], "feedback"),
    (["run", "idle", "--duration", "-1"], "duration"),
    (["run", "idle", "--duration", "inf"], "duration"),
    (["run", "idle", "--duration", "1e9"], "--duration"),
    (["run", "idle", "--seed", "-5"], "seed"),
    (["run", "idle", "--seed", "x"], "--seed"),
    (["run", "idle", "--out", ""], "--out"),
    (["run", "idle", "--out", "/dev/null"], "--out"),
    (["run", "idle", "--out", "/proc/twin-out"], "--out"),
    (["run", "idle", "--out", "README.md"], "--out"),
    (["check", "--json", "/tmp"], "--json"),
    (["check", "--json", ""], "--json"),
    (["check", "--json", "/proc/check.json"], "--json"),
    (["check", "--json", "/no/such/dir/c.json"], "--json"),
    (["check", "--seed", "x"], "--seed"),
    (["design"], "optimize"),
    (["design", "ellipses", "--points", "100000000"], "--points"),
    (["design", "ellipses", "--points", "1e3"], "--points"),
    (["design", "ellipses", "--json", "/tmp"], "--json"),
    (["design", "ellipses", "--out", ""], "--out"),
    (["design", "ellipses", "--out", "/dev/null"], "--out"),
    (["design", "datasheet", "--points", "1000"], "--points"),
    (["design", "optimize", "--resolution", "0.002"], "--resolution"),
    (["design", "optimize", "--workspace", "dexterous", "--workspace-step", "0.0005"],
     "--workspace-step"),
    (["report", "/no/such.mcap", "--out", "/tmp/x"], "RUN"),
    (["report", "README.md", "--out", "/tmp/x"], "RUN"),
    (["render", "/no/such.mcap", "--out", "/tmp/x.mp4"], "RUN"),
]


@pytest.mark.parametrize("argv, culprit", BAD_INPUT, ids=[" ".join(a) or "(none)"
                                                          for a, _ in BAD_INPUT])
def test_bad_input_is_one_line_and_exit_2(argv, culprit, capsys):
    code, err = call(argv, capsys)
    assert code == 2
    if argv == ["design"]:  # the sub-command list, as `twin design --help`
        assert any(culprit in line for line in err)
        return
    assert_one_line(err, culprit)


def test_size_refusal_gives_the_estimate_and_the_limit(capsys):
    code, err = call(["design", "datasheet", "--points", "1000"], capsys)
    assert code == 2 and "5,000,000,000 poses" in err[0]
    assert "needs about 8 TB" in err[0] and "the limit is 4 GB" in err[0]


def test_limits_follow_the_environment(monkeypatch, capsys):
    monkeypatch.setenv(cli.MEMORY_LIMIT_ENV, "0.01")
    code, err = call(["design", "ellipses", "--points", "100000"], capsys)
    assert code == 2 and "the limit is 10 MB" in err[0]


# -- broken models: exit 1, one line naming the file; no output folder -------------------------
def _mutated_models(tmp_path, name, mutate):
    d = tmp_path / "models"
    d.mkdir(exist_ok=True)
    for f in MODELS.glob("*.xml"):
        (d / f.name).write_text(f.read_text())
    p = d / f"{name}.xml"
    if mutate is None:
        p.unlink()
    else:
        p.write_text(mutate(p.read_text()))
    return d


def _cut(tag):
    def f(text):
        a, b = text.index(f"<{tag}>"), text.index(f"</{tag}>") + len(tag) + 3
        return text[:a] + text[b:]
    return f


MUTATIONS = {
    "truncated": ("haptic6dof", lambda t: t[: len(t) // 2], "does not compile"),
    "empty": ("haptic6dof", lambda t: "", "empty file"),
    "deleted": ("haptic6dof", None, "no such model file"),
    "no equality": ("haptic6dof", _cut("equality"), "equality"),
    "no actuator": ("haptic6dof", _cut("actuator"), "actuator"),
    "negative mass": ("haptic6dof", lambda t: t.replace('mass="0.06"', 'mass="-1"'), "mass"),
    "nan mass": ("haptic6dof", lambda t: t.replace('mass="0.06"', 'mass="nan"'), "mass='nan'"),
    "inf size": ("crs_a465", lambda t: t.replace('size="', 'size="inf ', 1), "not finite"),
    "negative damping": ("haptic6dof", lambda t: t.replace('damping="0.0003"', 'damping="-1"'),
                         "damping"),
    "renamed site": ("crs_a465", lambda t: t.replace('name="tool"', 'name="tool2"'), "'tool'"),
    "not xml": ("crs_a465", lambda t: "this is not XML", "does not compile"),
}


@pytest.mark.parametrize("case", sorted(MUTATIONS))
@pytest.mark.parametrize("command", ["check", "run"])
def test_broken_model_is_one_line_and_exit_1(case, command, tmp_path, monkeypatch, capsys):
    name, mutate, words = MUTATIONS[case]
    monkeypatch.setenv("TWIN_MODELS_DIR", str(_mutated_models(tmp_path, name, mutate)))
    out = tmp_path / "runs"
    argv = ["check"] if command == "check" else ["run", "idle", "--out", str(out)]
    code, err = call(argv, capsys)
    assert code == 1
    assert_one_line(err, f"{name}.xml")
    assert words in err[0]
    assert not out.exists()  # a run leaves no (empty) output folder


@pytest.mark.parametrize("case", sorted(MUTATIONS))
def test_load_model_refuses_each_mutation(case, tmp_path):
    name, mutate, words = MUTATIONS[case]
    d = _mutated_models(tmp_path, name, mutate)
    with pytest.raises(ModelError) as exc:
        load_model(d / f"{name}.xml")
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_the_project_models_pass_validation():
    for name in ("haptic6dof", "crs_a465", "scene"):
        load_model(MODELS / f"{name}.xml")


# -- runtime failures: exit 1, no 0-byte file ---------------------------------------------------
def test_disk_full_while_writing_json_leaves_no_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(check, "run", lambda seed=0, models=True: [check.Check("x", 0.0, 1.0)])

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("twin._outputs.os.fsync", full)
    target = tmp_path / "check.json"
    code, err = call(["check", "--no-models", "--json", str(target)], capsys)
    assert code == 1
    assert_one_line(err, "check.json")
    assert "disk full" in err[0]
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_disk_full_keeps_the_previous_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(check, "run", lambda seed=0, models=True: [check.Check("x", 0.0, 1.0)])
    target = tmp_path / "check.json"
    assert call(["check", "--no-models", "--json", str(target)], capsys)[0] == 0
    before = target.read_text()
    monkeypatch.setattr("twin._outputs.os.fsync",
                        lambda fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full")))
    assert call(["check", "--no-models", "--seed", "3", "--json", str(target)], capsys)[0] == 1
    assert target.read_text() == before and json.loads(before)["seed"] == 0


def test_design_disk_full_is_exit_1(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("twin._outputs.os.fsync",
                        lambda fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full")))
    code, err = call(["design", "ellipses", "--json", str(tmp_path / "e.json")], capsys)
    assert code == 1
    assert_one_line(err, "e.json")
    assert list(tmp_path.iterdir()) == []


def test_an_unknown_exception_is_an_internal_error(monkeypatch, capsys):
    def boom(*a, **k):
        raise RuntimeError("something\nbroke")

    monkeypatch.setattr("twin.scenarios.parameters", boom)
    code, err = call(["run", "idle"], capsys)
    assert code == 1
    assert_one_line(err, "internal error: RuntimeError: something broke (rerun with --debug")


@pytest.mark.parametrize("how", ["flag", "env"])
def test_debug_shows_the_traceback(how, monkeypatch, capsys):
    monkeypatch.setattr("twin.scenarios.parameters",
                        lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom")))
    argv = ["run", "idle"]
    if how == "flag":
        argv = ["--debug"] + argv
    else:
        monkeypatch.setenv("TWIN_DEBUG", "1")
    code, err = call(argv, capsys)
    assert code == 1
    assert err[0].startswith("Traceback") and "RuntimeError: boom" in "\n".join(err)
    assert err[-1].startswith("twin run: internal error")


@pytest.mark.parametrize("exc, code, words", [
    (KeyboardInterrupt(), 130, "interrupted (Ctrl-C)"),
    (cli.Terminated("SIGTERM"), 143, "interrupted (SIGTERM)"),
    (SystemExit(143), 143, "interrupted (SIGTERM)"),
    (MemoryError(), 1, "out of memory"),
])
def test_interruptions_and_memory(exc, code, words, monkeypatch, capsys):
    def raise_it(*a, **k):
        raise exc

    monkeypatch.setattr("twin.scenarios.parameters", raise_it)
    got, err = call(["run", "idle"], capsys)
    assert got == code
    assert_one_line(err, words)


def test_ctrl_c_during_an_import_is_an_interruption(monkeypatch, capsys):
    def raise_it(*a, **k):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as e:
            raise ImportError("cannot import name 'x'") from e

    monkeypatch.setattr("twin.scenarios.parameters", raise_it)
    code, err = call(["run", "idle"], capsys)
    assert code == 130
    assert_one_line(err, "interrupted (Ctrl-C)")


def test_sigterm_handler_is_restored_after_main(capsys):
    before = signal.getsignal(signal.SIGTERM)
    call(["run", "--list"], capsys)
    assert signal.getsignal(signal.SIGTERM) is before


# -- signals, as subprocesses -------------------------------------------------------------------
def _twin(*argv, **kw):
    return subprocess.Popen([sys.executable, "-m", "twin.cli", *argv], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.parametrize("sig, code, words", [(signal.SIGINT, 130, "interrupted (Ctrl-C)"),
                                              (signal.SIGTERM, 143, "interrupted (SIGTERM)")])
def test_signal_during_start_up(sig, code, words, tmp_path):
    p = _twin("run", "idle", "--duration", "600", "--quiet", "--out", str(tmp_path / "r"))
    time.sleep(0.7)  # inside main: the imports of the run
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    lines = err.strip().splitlines()
    lines = [x for x in lines if not x.startswith("twin run: compiling")]
    assert_one_line(lines, words)


def test_an_interruption_a_ctypes_callback_dropped_is_raised_after_the_compile(monkeypatch):
    """numba compiles through LLVM's callbacks, called by ctypes, which print and drop an
    exception raised in them: a Ctrl-C landing there while a cold cache compiles (minutes)
    was lost and the run went on.  The loop's construction runs under
    twin.teleop.run._interruption_kept, which raises the dropped one on its way out."""
    import ctypes
    import os

    from twin.teleop.run import _interruption_kept

    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT is handled by someone else here")
    dropped = []
    monkeypatch.setattr(sys, "unraisablehook", dropped.append)  # ctypes reports it so

    @ctypes.CFUNCTYPE(None)
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10000):  # the handler runs in here: its KeyboardInterrupt is dropped
            pass

    callback()  # the premise: no exception comes out of it
    assert dropped and issubclass(dropped[0].exc_type, KeyboardInterrupt)
    reached = False
    with pytest.raises(KeyboardInterrupt):
        with _interruption_kept():
            callback()
            reached = True
    assert reached and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    # the compile the drop broke off fails later: the error is the interruption's context
    with pytest.raises(KeyboardInterrupt) as info:
        with _interruption_kept():
            callback()
            raise RuntimeError("no compiled object yet")
    assert isinstance(info.value.__context__, RuntimeError)
    with pytest.raises(ValueError):  # no drop: the error is the error
        with _interruption_kept():
            raise ValueError("a bad parameter")


@pytest.mark.parametrize("where", ["scenario", "meter", "logger"])
def test_a_dropped_interruption_anywhere_in_the_start_up_stops_the_run(where, tmp_path,
                                                                      monkeypatch):
    """Every step of ``run_scenario``'s start-up that loads kernels (the scenario's scripts,
    the loop, the summary's meter, the log writer's) keeps a Ctrl-C that an LLVM callback
    dropped and raises it before the first tick (a SIGTERM dropped outside the loop's
    construction, which alone was covered, once ran ``twin run idle --duration 600`` to its
    end).  The log, once opened, is finished saying interrupted."""
    import ctypes
    import dataclasses
    import os

    import twin.log.writer as writer
    import twin.study.measures as measures
    from twin import scenarios
    from twin.log import read_run
    from twin.teleop.run import run_scenario

    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT is handled by someone else here")
    monkeypatch.setattr(sys, "unraisablehook", lambda u: None)  # ctypes reports the drop

    @ctypes.CFUNCTYPE(None)
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10000):  # the handler runs in here: its KeyboardInterrupt is dropped
            pass

    def dropping(fn):
        def call(*a, **k):
            out = fn(*a, **k)
            callback()
            return out
        return call

    params = scenarios.parameters("idle", duration=5.0)
    if where == "scenario":
        sc = scenarios.get("idle")
        monkeypatch.setattr(scenarios, "get", lambda name: dataclasses.replace(
            sc, build=dropping(sc.build)))
    else:
        target = {"meter": (measures.NetworkMeter, "__init__"),
                  "logger": (writer, "_warm_up")}[where]
        monkeypatch.setattr(*target, dropping(getattr(*target)))
    with pytest.raises(KeyboardInterrupt):
        run_scenario("idle", params, tmp_path, progress=False)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if where == "logger":
        run = read_run(tmp_path / "idle.mcap")
        assert run.complete and run.status == "interrupted" and len(run.rows()) == 0
        summary = json.loads((tmp_path / "idle.summary.json").read_text())
        assert summary["status"] == "interrupted" and summary["ticks"] == 0
    else:
        assert not (tmp_path / "idle.mcap").exists()


def test_a_signal_during_the_teardown_leaves_the_exit_code():
    """Once ``main`` has its code the outputs are finished: a Ctrl-C or SIGTERM during the
    interpreter's teardown (here from an atexit hook, which runs inside it) must not kill
    the process by the signal (it did: exit -15, no line, for 6 of 16 random signals)."""
    code = ("import atexit, os, signal\n"
            "import twin.cli as c\n"
            "c.main = lambda: 3\n"
            "atexit.register(lambda: (os.kill(os.getpid(), signal.SIGTERM),"
            " os.kill(os.getpid(), signal.SIGINT)))\n"
            "c.entry()\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 3 and p.stderr == "", (p.returncode, p.stderr)


def test_a_keyboard_interrupt_that_escaped_pyrun_code_does_not_kill_the_exit(tmp_path):
    """CPython ends a ``python -m`` process by SIGINT (exit -2, the code lost) when a
    KeyboardInterrupt once escaped code run through ``PyRun_*``, as mujoco's callbacks
    module runs code, even one ``main`` caught and reported: a Ctrl-C while a cold cache
    compiled gave "interrupted (Ctrl-C)" and then exit -2 for 1 in 8 tries under load.
    ``entry`` clears that flag before it exits with main's code."""
    (tmp_path / "escaped.py").write_text(
        "import ctypes\n"
        "import twin.cli as c\n"
        "def main():\n"
        "    ctypes.pythonapi.PyRun_SimpleStringFlags(b'raise KeyboardInterrupt', None)\n"
        "    return 130\n"
        "c.main = main\n"
        "c.entry()\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    p = subprocess.run([sys.executable, "-m", "escaped"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 130, (p.returncode, p.stderr)


def test_sigterm_mid_run_summary_and_log_agree(tmp_path):
    from twin._jit import cache_is_warm

    if not cache_is_warm():  # compile here (minutes, once), so the signal lands mid-run
        from twin import scenarios
        from twin.teleop.run import run_scenario

        run_scenario("idle", scenarios.parameters("idle", duration=0.01), tmp_path / "warm",
                     progress=False)  # the loop's and the log writer's kernels
    from twin.log import read_run

    out = tmp_path / "r"
    p = _twin("run", "idle", "--duration", "600", "--quiet", "--out", str(out))
    deadline = time.monotonic() + 60
    while not (out / "idle.mcap").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143
    assert_one_line(err.strip().splitlines(), "interrupted (SIGTERM)")
    summary = json.loads((out / "idle.summary.json").read_text())
    end = read_run(out / "idle.mcap", topics=[]).metadata["run_end"]
    assert summary["status"] == end["status"] == "interrupted"


def test_no_output_folder_when_the_run_is_refused(tmp_path, capsys):
    out = tmp_path / "new" / "runs"
    assert call(["run", "idle", "--set", "nosuch=1", "--out", str(out)], capsys)[0] == 2
    assert not (tmp_path / "new").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, err = call(["check", "--no-models", "--json", str(ro / "c.json")], capsys)
        assert code == 2
        assert_one_line(err, "--json")
    finally:
        ro.chmod(0o700)
