"""Pictures of the model files (twin.render.model): each is drawn, framed and not blank; the
CLI writes the PNG and refuses bad arguments in one line with exit code 2.

As in tests/test_render.py, frames are rendered in a subprocess with MUJOCO_GL=egl (another
test module may have imported mujoco with another backend), and the argument checks, which
need no OpenGL, run in-process.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from twin.render import model as render_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
W, H = 160, 120
#: The free-camera angles of `make model-pictures` (Makefile), per model file.
VIEWS = {"haptic6dof": (60.0, -25.0), "crs_a465": (120.0, -20.0), "scene": (110.0, -30.0)}
#: A pixel differs from the backdrop if one channel is off by more than this (0..255).
TOLERANCE = 8

_SCRIPT = """
import json, sys
import numpy as np
from twin.render.model import render_model
out, views, w, h = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
arrays, info = {}, {}
for name, (az, el) in views.items():
    p = render_model(f"models/{name}.xml", w, h, azimuth=az, elevation=el, mask=True)
    arrays[name + "/image"], arrays[name + "/mask"] = p.image, p.mask
    info[name] = {"keyframe": p.keyframe, "lit": p.lit}
np.savez(out, **arrays)
print(json.dumps(info))
"""


def _env():
    return dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))


@pytest.fixture(scope="module")
def pictures(tmp_path_factory):
    out = tmp_path_factory.mktemp("model_pictures") / "pictures.npz"
    argv = [sys.executable, "-c", _SCRIPT, str(out), json.dumps(VIEWS), str(W), str(H)]
    res = subprocess.run(argv, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout.strip().splitlines()[-1])
    with np.load(out) as z:
        return {n: (z[n + "/image"], z[n + "/mask"], info[n]) for n in VIEWS}


@pytest.mark.parametrize("name", list(VIEWS))
def test_picture_shows_the_robot_framed(pictures, name):
    img, mask, info = pictures[name]
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert info["keyframe"] == "home"
    assert img.astype(float).mean(axis=2).var() > 100.0  # not uniform (a blank frame: 0)
    # The robots' geoms (bodies other than the world) cover a sensible part of the frame:
    # neither lost in the distance nor cropped to a close-up.
    assert 0.02 <= mask.mean() <= 0.9, mask.mean()
    # Nothing of the robots is cut off: no robot pixel on the frame's border.
    border = np.concatenate([mask[0], mask[-1], mask[:, 0], mask[:, -1]])
    assert not border.any()
    if name == "scene":  # drawn with its own lights, floor, desk and table
        assert not info["lit"]
        return
    # Robot-only files: a flat backdrop; what differs from it is the robot (the mask, up to
    # antialiased edges and the visible sites).
    assert info["lit"]
    off = np.abs(img.astype(int) - np.array(render_model.BACKDROP_RGB8)).max(axis=2) > TOLERANCE
    assert 0.02 <= off.mean() <= 0.9, off.mean()
    assert (off == mask).mean() > 0.95
    corners = np.stack([img[0, 0], img[0, -1], img[-1, 0], img[-1, -1]]).astype(int)
    assert np.abs(corners - np.array(render_model.BACKDROP_RGB8)).max() <= TOLERANCE


def test_cli_writes_the_png(tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "crs.png"
    res = subprocess.run([sys.executable, "-m", "twin.render.model", "models/crs_a465.xml",
                          "--out", str(out), "--width", str(W), "--height", str(H),
                          "--no-shadows"],
                         cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert iio.imread(out).shape == (H, W, 3)
    assert "at home" in res.stdout and str(out) in res.stdout


@pytest.mark.parametrize("argv, word", [
    (["{tmp}/missing.xml", "--out", "{tmp}/a.png"], "MODEL"),
    (["README.md", "--out", "{tmp}/a.png"], "MODEL"),
    (["models/scene.xml", "--out", "{tmp}/a.jpg"], "--out"),
    (["models/scene.xml", "--out", "{tmp}/no/such/dir/a.png"], "--out"),
    (["models/scene.xml", "--out", "{tmp}/a.png", "--width", "0"], "--width"),
    (["models/scene.xml", "--out", "{tmp}/a.png", "--height", "-5"], "--height"),
    (["models/scene.xml", "--out", "{tmp}/a.png", "--height", "abc"], "--height"),
    (["models/scene.xml", "--out", "{tmp}/a.png", "--elevation", "90"], "--elevation"),
    (["models/scene.xml", "--out", "{tmp}/a.png", "--azimuth", "nan"], "--azimuth"),
    (["models/scene.xml", "--out", "{tmp}/a.png", "--camera", "nope"], "--camera"),
    (["{tmp}/bad.xml", "--out", "{tmp}/a.png"], "MODEL"),
])
def test_bad_input_exit_2(tmp_path, capsys, monkeypatch, argv, word):
    monkeypatch.chdir(ROOT)
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><geom type='nope'/></mujoco>")
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert render_model.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"twin.render.model: {word}:"), err
    if word == "--camera":
        assert "overview, master_closeup, slave_closeup" in err
    assert not any(tmp_path.glob("a.*"))


def test_committed_pictures_match_the_makefile_and_the_readmes():
    """`make model-pictures` renders what this test renders (VIEWS), each README quotes its
    command exactly, and the committed pictures are there, 800x600 PNG, under 300 KB."""
    import re

    from PIL import Image

    lines = [ln.strip() for ln in (ROOT / "Makefile").read_text().splitlines()
             if "-m twin.render.model" in ln]
    assert len(lines) == len(VIEWS)
    for line in lines:
        m = re.search(r"models/(\w+)\.xml --out (models/images/\1\.png) "
                      r"--azimuth (\S+) --elevation (\S+)$", line)
        assert m, line
        name, png = m.group(1), ROOT / m.group(2)
        assert (float(m.group(3)), float(m.group(4))) == VIEWS[name]
        readme = ROOT / "models" / ("README.md" if name == "scene" else f"{name}.md")
        text = readme.read_text()
        assert line.replace("$(BIN)", ".venv/bin") in text, readme
        assert f"](images/{name}.png)" in text and "`home` keyframe" in text
        with Image.open(png) as im:
            assert im.format == "PNG" and im.size == (800, 600)
        assert png.stat().st_size < 300_000
