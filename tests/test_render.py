"""Offscreen renders of logged runs (twin.render): replay fidelity, PNG/MP4 output, CLI errors.

Rendering needs an OpenGL backend that works headless (EGL).  MUJOCO_GL is read when mujoco
is first imported; other test modules may import it earlier in this pytest process with
another backend, so the frames are rendered in a subprocess with MUJOCO_GL=egl, and only the
GL-free parts (replay, argument checks) run in-process.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from twin.render import cli as render_cli  # noqa: E402
from twin.render.replay import Replay  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: A frame of the scene has floor, robots, table and a black sky: its grey-level variance is
#: in the thousands; a blank (one-colour) frame has 0.  Threshold well below the real value.
MIN_VARIANCE = 100.0


def _contact_log(tmp_path_factory, exact_log: bool) -> Path:
    from twin import scenarios
    from twin.teleop.run import run_scenario

    out = tmp_path_factory.mktemp("render_run")
    params = scenarios.parameters("contact", ["approach=0.3", "hold=0.2"], duration=0.8)
    summary = run_scenario("contact", params, out, progress=False, exact_log=exact_log)
    return Path(summary["log"])


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    """A log as ``twin run`` writes it (at twin.log.resolution's resolution)."""
    return _contact_log(tmp_path_factory, exact_log=False)


@pytest.fixture(scope="module", params=["exact", "resolution"])
def logs(request, tmp_path_factory, run_log):
    """The same run's log kept exactly and at the default resolution, with the bound on the
    replayed tool point's distance from the logged one: exact, only the forward kinematics'
    rounding; at the resolution, half a quantum on the logged point and on each joint angle
    (times the distance of its axis from the tool)."""
    from twin.kinematics import CrsA465
    from twin.log.resolution import QUANTUM

    if request.param == "exact":
        return _contact_log(tmp_path_factory, exact_log=True), 1e-9
    arm = CrsA465()
    reach = arm.a2 + arm.d4 + arm.d6  # Table 5.1: no joint axis is farther from the tool
    return run_log, QUANTUM / 2 * (1 + 6 * reach) + 1e-9


def _render(*args, timeout=300):
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "twin.render.cli", *map(str, args), "--quiet"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def test_replay_sets_the_logged_state(logs):
    from twin.log import read_run

    run_log, atol = logs
    rp = Replay(run_log)
    times = rp.frame_times(15.0)
    assert times[0] == pytest.approx(rp.t_start) and times[-1] <= rp.t_end + 1e-12
    im, js = rp.apply(rp.t_end)
    run = read_run(run_log)
    pose = run.series("/slave/pose")
    q = run.series("/slave/joint_state")["position"]
    assert js == len(q) - 1
    np.testing.assert_array_equal(rp.scene.slave.joint_angles(), q[-1])
    # The tool site after replay of the last frame is the logged actual tool point.
    tool = rp.scene.slave.tool_pose()[:3, 3]
    np.testing.assert_allclose(tool, pose["pose.position"][-1], rtol=0, atol=atol)
    qm = run.series("/master/joint_state")["position"][im]
    np.testing.assert_allclose(rp.scene.master.motor_angles(), qm, rtol=0, atol=0)
    assert rp.scene.data.time == rp.t_end  # time set, never stepped


def test_forces_are_in_world_frame(run_log):
    from twin.log import read_run

    rp = Replay(run_log)
    run = read_run(run_log)
    fm = run.series("/master/wrench_cmd")["force"]
    fs = run.series("/slave/wrench")["force"]
    k = int(np.argmax(np.linalg.norm(fs, axis=1)))  # the hardest push
    t = float(run.series("/slave/wrench")["t"][k])
    rp.apply(t)
    f = rp.forces(t)
    sc = rp.scene
    np.testing.assert_allclose(f.slave[0], sc.data.site_xpos[sc.slave.site_tool])
    R = sc.data.site_xmat[sc.slave.site_ft].reshape(3, 3)
    np.testing.assert_allclose(R.T @ f.slave[1], fs[k], atol=1e-12)
    assert np.linalg.norm(f.slave[1]) == pytest.approx(np.linalg.norm(fs[k]))
    i = int(np.searchsorted(run.series("/master/wrench_cmd")["t"], t, side="right")) - 1
    Rb = sc.master.T_world_base()[:3, :3]
    np.testing.assert_allclose(Rb.T @ f.master[1], fm[i], atol=1e-12)


def test_png_key_frames_are_not_blank(run_log, tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "keys.png"
    res = _render(run_log, "--out", out, "--keyframes", "2", "--width", "320",
                  "--height", "240", "--camera", "slave_closeup", "--no-shadows")
    assert res.returncode == 0, res.stderr
    img = iio.imread(out)
    assert img.shape == (240, 640, 3)  # two 320x240 key frames side by side
    for tile in (img[:, :320], img[:, 320:]):
        grey = tile.astype(float).mean(axis=2)
        assert grey.var() > MIN_VARIANCE
        assert len(np.unique(tile.reshape(-1, 3), axis=0)) > 10


def test_mp4_frame_count_and_size(run_log, tmp_path):
    from twin.log import read_run

    out = tmp_path / "run.mp4"
    res = _render(run_log, "--out", out, "--fps", "5", "--width", "320", "--height", "240",
                  "--no-shadows")
    assert res.returncode == 0, res.stderr
    run = read_run(run_log)
    t = run.series("/slave/joint_state")["t"]
    expected = int(np.floor((t[-1] - t[0]) * 5 + 1e-9)) + 1  # 0.8 s run: frames at 0..0.8 s
    n, first = _mp4_count_and_first(out)
    assert n == expected and first.shape == (240, 320, 3)
    assert f"render: {expected} frames" in res.stdout


def _mp4_count_and_first(path):
    """Frame count (ffmpeg decodes the whole file) and the first frame.  Iterating the
    reader to its end leaves ffmpeg pipes unclosed (a ResourceWarning: an error here)."""
    import imageio.v2 as iio2

    r = iio2.get_reader(str(path), format="FFMPEG")
    try:
        return r.count_frames(), np.asarray(r.get_data(0))
    finally:
        r.close()


@pytest.mark.parametrize("argv, word", [
    (["{missing}", "--out", "{tmp}/a.mp4"], "RUN"),
    (["{log}", "--out", "{tmp}/a.avi"], "--out"),
    (["{log}", "--out", "{tmp}/a.mp4", "--width", "650"], "--width"),
    (["{log}", "--out", "{tmp}/a.mp4", "--height", "abc"], "--height"),
    (["{log}", "--out", "{tmp}/a.mp4", "--fps", "0"], "--fps"),
    (["{log}", "--out", "{tmp}/a.png", "--camera", "nope"], "--camera"),
    (["{log}", "--out", "{tmp}/no/such/dir/a.png"], "--out"),
    (["{log}", "--out", "{tmp}/a.mp4", "--plot", "bars"], "--plot"),
])
def test_bad_input_exit_2(run_log, tmp_path, capsys, argv, word):
    subs = {"missing": tmp_path / "missing.mcap", "tmp": tmp_path, "log": run_log}
    argv = [a.format(**subs) for a in argv]
    assert render_cli.main(argv + ["--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"twin render: {word}:"), err
    if word == "--camera":
        assert "split, overview, master_closeup, slave_closeup" in err
    if word == "--plot":
        assert "auto, error, force, none" in err
    if argv[2].endswith(".avi"):
        assert ".mp4, .gif, .png" in err
    assert not any(tmp_path.glob("a.*"))


@pytest.fixture(scope="module")
def golden_log(tmp_path_factory):
    """A log format 2 file written from the contact golden's rows (no loop run)."""
    import json

    from twin import scenarios
    from twin.log import RunLogger
    from twin.log.golden import load_golden, rows_from_arrays

    arrays = load_golden("contact")
    params = scenarios.parameters("contact", ["duration=2.0", "approach=0.8", "hold=0.3"])
    path = tmp_path_factory.mktemp("golden_render") / "contact.mcap"
    rows = rows_from_arrays(arrays)
    events = [tuple(e) for e in json.loads(str(arrays["events"]))]
    with RunLogger(path, {"scenario": "contact", "seed": 0, "parameters": params}) as log:
        for s in range(0, len(rows), 50):
            b = rows[s:s + 50]
            log.write_block(b, [e for e in events if b[0, 0] <= e[0] <= b[-1, 0]])
    return path


def test_replay_of_a_format_2_log_sets_the_logged_state(golden_log):
    """Every logged row is there (1 kHz) and the replayed scene is the logged one."""
    from twin.log import read_run
    from twin.log.golden import load_golden

    golden = load_golden("contact")
    rp = Replay(golden_log)
    assert rp.parameters["table_height"] == pytest.approx(
        read_run(golden_log).metadata["scenario"]["parameters"]["table_height"])
    np.testing.assert_array_equal(rp._qs, golden["/slave/joint_state|position"])
    np.testing.assert_array_equal(rp._qm, golden["/master/joint_state|position"])
    im, js = rp.apply(rp.t_end)
    assert js == len(golden["/slave/joint_state|t"]) - 1
    np.testing.assert_array_equal(rp.scene.slave.joint_angles(),
                                  golden["/slave/joint_state|position"][-1])
    tool = rp.scene.slave.tool_pose()[:3, 3]
    np.testing.assert_allclose(tool, golden["/slave/pose|pose.position"][-1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rp.scene.master.motor_angles(),
                                  golden["/master/joint_state|position"][im])


def test_format_1_log_is_refused_in_one_line(tmp_path, capsys):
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
    assert render_cli.main([str(old), "--out", str(tmp_path / "a.png"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("twin render: RUN:")
    assert "log format 1" in err and "log format 2, 3, 4 or 5 only" in err
    assert not (tmp_path / "a.png").exists()
