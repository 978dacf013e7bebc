"""Offscreen renders replaying logged runs (``twin render RUN.mcap --out FILE``).

    from twin.render import render_run
    info = render_run("runs/contact.mcap", "contact.mp4")   # + contact.thumb.png

A replay, not a re-simulation: every frame puts the logged joint states into the rebuilt
scene and runs ``mj_forward`` (see :mod:`twin.render.replay`).  A frame: the master's and
the slave's close-ups side by side (``camera="split"``, :mod:`twin.render.views`) or one
scene camera, force arrows labelled in N (:mod:`twin.render.arrows`), and a plot strip of
position error or force with a cursor at the frame's time (:mod:`twin.render.strip`).
Output format by the extension of ``out_path``: ``.mp4`` (libx264) or ``.gif``, each with a
thumbnail ``NAME.thumb.png`` beside it, or ``.png`` (one contact sheet of key frames).
Headless: importing this package sets ``MUJOCO_GL=egl`` unless it is set, which only helps
if mujoco was not imported before.  Docs: docs/render.md.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from .strip import KINDS as PLOTS  # noqa: E402
from .video import FORMATS, SPLIT  # noqa: E402

DEFAULT_CAMERA = SPLIT
DEFAULT_FPS = 15.0
DEFAULT_KEYFRAMES = 6
MAX_SIZE = (3840, 2160)

__all__ = ["DEFAULT_CAMERA", "DEFAULT_FPS", "FORMATS", "PLOTS", "RenderError", "gl_backend",
           "render_run", "thumbnail_path"]


class RenderError(ValueError):
    """Bad input to :func:`render_run`; ``arg`` names the offending argument."""

    def __init__(self, arg: str, message: str):
        super().__init__(f"{arg}: {message}")
        self.arg = arg


def gl_backend() -> str:
    """The OpenGL backend mujoco uses in this process (``egl``, ``glfw``, ``osmesa``, ...)."""
    import mujoco

    return mujoco.GLContext.__module__.rsplit(".", 1)[-1]


def thumbnail_path(out_path) -> Path:
    """Where the thumbnail of a video ``out_path`` goes: ``NAME.thumb.png`` beside it."""
    out = Path(out_path)
    return out.with_name(out.stem + ".thumb.png")


def check_inputs(mcap_path, out_path, fps, width, height, keyframes=DEFAULT_KEYFRAMES,
                 plot="auto"):
    """Validate everything that does not need the log; raises :class:`RenderError`.
    Returns (mcap Path, out Path, extension)."""
    src, out = Path(mcap_path), Path(out_path)
    if not src.is_file():
        raise RenderError("RUN", f"no such file: {str(src)!r}")
    ext = out.suffix.lower()
    if ext not in FORMATS:
        raise RenderError("--out", f"unknown extension {out.suffix or '(none)'!r} of "
                                   f"{str(out)!r}; valid: {', '.join(FORMATS)}")
    if not out.parent.is_dir():
        raise RenderError("--out", f"directory {str(out.parent)!r} does not exist")
    if not (isinstance(fps, int | float) and math.isfinite(fps) and 0 < fps <= 1000):
        raise RenderError("--fps", f"must be in (0, 1000] frames per simulated second, "
                                   f"got {fps!r}")
    for name, v, vmax in (("--width", width, MAX_SIZE[0]), ("--height", height, MAX_SIZE[1])):
        if not (isinstance(v, int) and 16 <= v <= vmax):
            raise RenderError(name, f"must be an integer in 16..{vmax} pixels, got {v!r}")
        if ext == ".mp4" and v % 16:
            raise RenderError(name, f"{v} is not a multiple of 16 (required for .mp4)")
    if not (isinstance(keyframes, int) and 1 <= keyframes <= 64):
        raise RenderError("--keyframes", f"must be an integer in 1..64, got {keyframes!r}")
    if plot not in PLOTS:
        raise RenderError("--plot", f"unknown plot {plot!r}; valid: {', '.join(PLOTS)}")
    return src, out, ext


def render_run(mcap_path, out_path, camera: str = DEFAULT_CAMERA, fps: float = DEFAULT_FPS,
               width: int = 640, height: int = 480, keyframes: int = DEFAULT_KEYFRAMES,
               shadows: bool = True, plot: str = "auto", progress=None) -> dict:
    """Render the run logged in ``mcap_path`` to ``out_path`` (format by extension).

    ``camera``: ``"split"`` (the two close-up panes) or a scene camera.  ``fps``: frames per
    second of simulated time (also the playback rate of .mp4/.gif, so videos play in real
    time).  ``width`` x ``height``: the whole frame (panes and strip).  ``plot``: the strip
    (``auto``, ``error``, ``force``, ``none``).  ``.png``: ``keyframes`` frames evenly spaced
    from the first to the last logged time, tiled 3 per row into the one file ``out_path``;
    .mp4/.gif also write the thumbnail :func:`thumbnail_path` (the frame at the peak of the
    strip's first curve, at half the frame's width and height).  ``shadows=False``: no
    shadow mapping (about 4x faster on CPU rendering).  ``progress``: optional callable
    ``(done, total)``.

    Returns ``{"out", "format", "camera", "plot", "width", "height", "frames",
    "frame_times_s": (first, last), "simulated_s", "wall_time_s", "render_fps", "setup_s",
    "thumbnail", "thumbnail_time_s", "arrow_scales"}``; ``render_fps`` is frames rendered
    (and encoded) per wall-clock second, scene setup excluded; ``thumbnail`` is None for
    .png.  Raises :class:`RenderError` on bad input.
    """
    import numpy as np

    from .replay import Replay, ReplayError
    from .video import FrameRenderer, GifWriter, Mp4Writer, contact_sheet, write_png

    src, out, ext = check_inputs(mcap_path, out_path, fps, width, height, keyframes, plot)
    t0 = time.perf_counter()
    try:
        replay = Replay(src)
    except (ReplayError, ValueError, KeyError) as exc:
        raise RenderError("RUN", f"cannot replay {str(src)!r}: {exc}") from exc
    cams = [SPLIT, *replay.camera_names()]
    if camera not in cams:
        raise RenderError("--camera", f"unknown camera {camera!r}; valid: {', '.join(cams)}")
    if ext == ".png":
        times = np.linspace(replay.t_start, replay.t_end, keyframes)
    else:
        times = replay.frame_times(fps)
    thumb = thumb_t = None
    with FrameRenderer(replay, camera, width, height, shadows, plot) as fr:
        strip = fr.strip
        k_thumb = len(times) // 2
        if strip is not None and strip.curves and len(strip.curves[0].t):
            c = strip.curves[0]
            t_peak = float(c.t[int(np.nanargmax(c.y))])
            k_thumb = int(np.argmin(np.abs(times - t_peak)))
        setup = time.perf_counter() - t0
        t1 = time.perf_counter()
        if ext == ".png":
            frames = []
            for k, t in enumerate(times):
                frames.append(fr.frame(float(t)))
                if progress:
                    progress(k + 1, len(times))
            write_png(out, contact_sheet(frames))
        else:
            writer = Mp4Writer(out, fps) if ext == ".mp4" else GifWriter(out, fps)
            try:
                for k, t in enumerate(times):
                    img = fr.frame(float(t))
                    writer.append(img)
                    if k == k_thumb:
                        thumb, thumb_t = img, float(t)
                    if progress:
                        progress(k + 1, len(times))
            finally:
                writer.close()
            thumb = write_thumbnail(thumbnail_path(out), thumb)
        kind = strip.kind if strip is not None else "none"
        scales = dict(fr.scales)
    wall = time.perf_counter() - t1
    return {"out": str(out), "format": ext[1:], "camera": camera, "plot": kind,
            "width": width, "height": height, "shadows": shadows, "frames": len(times),
            "frame_times_s": (float(times[0]), float(times[-1])),
            "simulated_s": replay.t_end - replay.t_start, "wall_time_s": wall,
            "render_fps": len(times) / wall if wall > 0 else float("inf"), "setup_s": setup,
            "thumbnail": thumb, "thumbnail_time_s": thumb_t, "arrow_scales": scales}


def write_thumbnail(path: Path, frame) -> str:
    """``frame`` at half its width and height (Lanczos) as the PNG ``path``; its path."""
    from PIL import Image

    im = Image.fromarray(frame)
    im.resize((max(1, im.width // 2), max(1, im.height // 2)), Image.LANCZOS).save(path)
    return str(path)
