"""What a replay frame shows (twin.render): two close-up panes without sky that both change,
force arrows whose length follows the force, a plot strip whose cursor follows the time,
and a thumbnail beside the video.

Frames are rendered with EGL in a subprocess (MUJOCO_GL is read when mujoco is first
imported; another test module may have imported it first in this process) which saves the
raw frames and what the renderer placed (pane boxes, strip axes, arrows) to an .npz; the
checks read pixels of those frames.  GL-free parts (the strip, the scale, the sky test of a
view) run in-process.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.render import arrows, strip, views

ROOT = Path(__file__).resolve().parents[1]

#: The probe run in the EGL subprocess: frames of RUN at TIMES to OUT.npz (+ OUT.json).
PROBE = r"""
import json, sys
import numpy as np
from twin.render.replay import Replay
from twin.render.video import FrameRenderer
run, out, camera, times = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
rp = Replay(run)
fr = FrameRenderer(rp, camera, 320, 240, shadows=False)
frames, panes, meta = [], [], []
for t in times:
    frames.append(fr.frame(t))
    panes.append(np.concatenate([p.reshape(-1, 3) for p in fr.last_panes]))
    meta.append({"arrows": [dict(kind=a.kind, magnitude=a.magnitude, scale=a.scale,
                                 force=a.force.tolist(), tail_px=a.tail_px,
                                 head_px=a.head_px, depths=a.depths)
                                 for a in fr.last_arrows],
                 "column": fr.strip.column(t) if fr.strip else None})
s = fr.strip
info = {"panes": [[p.x, p.width] for p in fr.panes], "pane_height": fr.pane_height,
        "strip": None if s is None else dict(x0=s.x0, x1=s.x1, t0=s.t0, t1=s.t1,
                                              y_top=s.y_top, y_bottom=s.y_bottom, kind=s.kind),
        "scales": fr.scales, "frames": meta, "t_tare": rp.t_tare}
np.savez(out + ".npz", frames=np.stack(frames), panes=np.stack(panes))
open(out + ".json", "w").write(json.dumps(info))
"""


def _probe(run_log, out: Path, times, camera="split"):
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-c", PROBE, str(run_log), str(out), camera,
                          json.dumps([float(t) for t in times])],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    data = np.load(str(out) + ".npz")
    return data["frames"], json.loads(Path(str(out) + ".json").read_text())


@pytest.fixture(scope="module")
def contact_log(tmp_path_factory):
    """A short contact run: the slave goes down 88 mm onto the table, the master follows."""
    from twin import scenarios
    from twin.teleop.run import run_scenario

    params = scenarios.parameters("contact", ["approach=0.3", "hold=0.2"], duration=0.8)
    return Path(run_scenario("contact", params, tmp_path_factory.mktemp("frame_contact"),
                             progress=False)["log"])


@pytest.fixture(scope="module")
def contact_frames(contact_log, tmp_path_factory):
    times = [0.02, 0.4, 0.79]
    frames, info = _probe(contact_log, tmp_path_factory.mktemp("probe") / "c", times)
    return times, frames, info


def _black_rows(img: np.ndarray) -> np.ndarray:
    """Per row, the fraction of pure-black pixels (the scene's background: no skybox)."""
    return np.all(img == 0, axis=2).mean(axis=1)


def test_split_panes_show_no_sky_and_the_named_camera_does(contact_frames, contact_log,
                                                           tmp_path):
    times, frames, info = contact_frames
    ph = info["pane_height"]
    assert len(info["panes"]) == 2
    for img in frames:
        assert img.shape == (240, 320, 3)
        black = _black_rows(img[:ph])
        assert black.max() < 0.05, f"a row of the panes is {black.max():.0%} black"
    # The detector finds the sky where it is: the scene's own close-up camera.
    named, _ = _probe(contact_log, tmp_path / "n", [0.4], camera="master_closeup")
    top = _black_rows(named[0][:ph // 4])
    assert top.max() > 0.9


def test_both_panes_change_as_the_robots_move(contact_frames):
    times, frames, info = contact_frames
    ph = info["pane_height"]
    first, last = frames[0].astype(int), frames[-1].astype(int)
    for x, w in info["panes"]:
        a, b = first[:ph, x:x + w], last[:ph, x:x + w]
        changed = np.any(np.abs(a - b) > 20, axis=2).mean()
        assert changed > 0.02, f"pane at x={x}: {changed:.2%} of its pixels changed"


def test_cursor_moves_with_time(contact_frames):
    times, frames, info = contact_frames
    s, ph = info["strip"], info["pane_height"]
    assert s["kind"] == "force"  # the contact run renders force on the master
    cols = []
    for img, t in zip(frames, times, strict=True):
        band = img[ph + int(s["y_top"]) + 2:ph + int(s["y_bottom"]) - 2]
        hit = np.all(band == strip.CURSOR_RGB, axis=2)
        xs = np.flatnonzero(hit.sum(axis=0) > 0.8 * band.shape[0])  # a full-height line
        assert len(xs), f"no cursor at t = {t}"
        expected = s["x0"] + (t - s["t0"]) / (s["t1"] - s["t0"]) * (s["x1"] - s["x0"])
        assert abs(xs.mean() - expected) <= 1.5
        cols.append(xs.mean())
    assert cols[0] < cols[1] < cols[2]


@pytest.fixture(scope="module")
def push_log(tmp_path_factory):
    """A force-feedback run whose first push (along the slave axis mapped to master x)
    ramps from 0 at t = 1.0 s to 25 N at 1.6 s."""
    from twin import scenarios
    from twin.teleop.run import run_scenario

    params = scenarios.parameters("force-feedback", ["ramp=0.6", "hold=0.2", "rest=0.2"],
                                  duration=1.8)
    return Path(run_scenario("force-feedback", params, tmp_path_factory.mktemp("frame_push"),
                             progress=False)["log"])


def test_force_arrows_scale_with_the_force(push_log, tmp_path):
    frames, info = _probe(push_log, tmp_path / "p", [1.25, 1.55])
    ph = info["pane_height"]
    for kind, rgb, (x, w) in (("master", arrows.MASTER_RGB, info["panes"][0]),
                              ("slave", arrows.SLAVE_RGB, info["panes"][1])):
        a, b = (next(a for a in f["arrows"] if a["kind"] == kind) for f in info["frames"])
        assert a["scale"] == b["scale"] == info["scales"][kind] > 0
        assert b["magnitude"] > 2.0 * a["magnitude"] > 0
        fa, fb = np.array(a["force"]), np.array(b["force"])
        cos = fa @ fb / np.linalg.norm(fa) / np.linalg.norm(fb)
        assert cos > np.cos(np.radians(2))  # one push direction
        # Parallel forces from (nearly) the same tail: the shorter arrow's head (tail +
        # scale Fa in the world) lies on the longer one, so it projects onto the longer
        # arrow's shaft between its tail and its head.
        tail, head = np.array(b["tail_px"]), np.array(b["head_px"])
        assert np.linalg.norm(np.subtract(a["tail_px"], b["tail_px"])) < 2.0
        lb = np.linalg.norm(head - tail)
        u = (head - tail) / lb
        rel = np.array(a["head_px"]) - tail
        la = rel @ u
        assert abs(rel[0] * u[1] - rel[1] * u[0]) < 1.5  # on the line
        assert 4.0 < la < lb - 8.0
        # Pixel lengths follow the forces through the pinhole camera: an offset s (m) from
        # a tail at depth zt to a head at depth zh images to ~ s / (zt zh); what is left
        # is the tail's sideways shift (the pushed slave deflects by about 1 px).
        (zta, zha), (ztb, zhb) = a["depths"], b["depths"]
        la = np.linalg.norm(np.subtract(a["head_px"], a["tail_px"]))
        expected = a["magnitude"] / b["magnitude"] * (ztb * zhb) / (zta * zha)
        assert la / lb == pytest.approx(expected, rel=0.02)
        # In the pixels: beyond where the shorter arrow ends, the longer one's shaft is drawn.
        span = np.linspace(la + 6.0, lb - 4.0, 12)
        pts = np.round(tail + span[:, None] * u).astype(int)
        assert np.all((pts[:, 0] >= x) & (pts[:, 0] < x + w) & (pts[:, 1] < ph))
        on = [np.mean([np.all(f[py, px] == rgb) for px, py in pts]) for f in frames]
        assert on[1] >= 0.8 and on[0] <= 0.2, on


def test_thumbnail_beside_the_video(contact_log, tmp_path):
    from PIL import Image

    out = tmp_path / "run.mp4"
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    res = subprocess.run([sys.executable, "-m", "twin.render.cli", str(contact_log), "--out",
                          str(out), "--fps", "5", "--width", "320", "--height", "240",
                          "--no-shadows", "--quiet"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    thumb = tmp_path / "run.thumb.png"
    assert out.is_file() and thumb.is_file()
    assert f"thumbnail {thumb}" in res.stdout
    img = np.asarray(Image.open(thumb).convert("RGB"))
    assert img.shape == (120, 160, 3)  # half the frame's width and height
    assert img.astype(float).mean(axis=2).var() > 100.0  # a picture, not a blank


# ---- GL-free parts ----

def test_nice_scale_is_a_round_number_within_the_length():
    for length, force in ((0.2, 0.58), (0.42, 25.3), (0.1, 3.0), (1.0, 1.0), (0.3, 7e-4)):
        s = arrows.nice_scale(length, force)
        assert s * force <= length * (1 + 1e-12)
        assert s * force > length / 2.5  # the coarsest step of 1, 2, 2.5, 5 is 2.5x
        mant = s / 10.0 ** np.floor(np.log10(s) + 1e-12)
        assert any(np.isclose(mant, m) for m in (1, 2, 2.5, 5))
    assert arrows.nice_scale(0.2, 0.0) == 0.0  # no force: no arrow
    assert arrows.scale_text(0.25) == "25 cm per N"
    assert arrows.scale_text(0.005) == "5 mm per N"


def test_sky_free_needs_the_corner_rays_on_the_floor():
    floor = (np.zeros(2), np.array([3.0, 3.0]))
    look = np.array([0.0, 0.0, 0.5])
    assert views.sky_free(look, 1.0, 90.0, -80.0, 45.0, 1.0, floor)
    assert not views.sky_free(look, 1.0, 90.0, -10.0, 45.0, 1.0, floor)  # top rays rise
    # Steep enough for an infinite floor, not for a small one.
    assert views.sky_free(look, 1.0, 90.0, -30.0, 45.0, 1.0, None)
    assert not views.sky_free(look, 1.0, 90.0, -30.0, 45.0, 1.0,
                              (np.zeros(2), np.array([0.5, 0.5])))


def test_strip_maps_time_to_columns_and_keeps_the_peak(contact_log):
    from twin.log import read_run

    run = read_run(contact_log)
    t = run.series("/slave/wrench")["t"]
    s = strip.Strip(run, t[0], t[-1], 320, 60, "auto", t_tare=0.15)
    assert s.kind == "force"
    assert s.column(t[0]) == round(s.x0) and s.column(t[-1]) == round(s.x1)
    c = s.curves[0]  # |F/T|, tared: nothing drawn before the tare
    assert c.t[0] >= 0.15 - 1e-9
    k = int(np.argmax(c.y))
    x, y = s.column(c.t[k]), s.row(c.y[k])
    patch = s.image[max(0, y - 1):y + 2, max(0, x - 1):x + 2]
    assert np.any(np.all(patch == c.rgb, axis=-1)), "the peak is not drawn"
    assert s.ylim[False][1] >= c.y[k] > 0.5 * s.ylim[False][1]  # axis from 0 to the peak
    img = s.draw(float(c.t[k]))
    assert np.all(img[int(s.y_top) + 2:int(s.y_bottom) - 2, x] == strip.CURSOR_RGB)
    assert not np.any(np.all(s.image == strip.CURSOR_RGB, axis=-1))  # only in draw()
