"""Offscreen frames of a :class:`~twin.render.replay.Replay` and the output writers.

A frame is composed of panes drawn with ``mujoco.Renderer`` (one per pane; set
``MUJOCO_GL=egl`` before mujoco is first imported for headless use), the force arrows and
text drawn over them with Pillow, and the plot strip under them (docs/render.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMATS = (".mp4", ".gif", ".png")
#: ``--camera`` value of the two close-up panes side by side (the default).
SPLIT = "split"
PANE_TITLES = {"master": "master (haptic device)", "slave": "slave (CRS A465)"}
DIVIDER_RGB = (255, 255, 255)


@dataclass
class Pane:
    """One rendered view in the frame: columns ``x`` .. ``x + width`` of the top rows."""

    title: str
    x: int
    width: int
    camera: object  # a scene camera name or a mujoco.MjvCamera
    renderer: object = None


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizing
        return ImageFont.load_default()


class FrameRenderer:
    """Frames of a replay: the panes (``camera="split"``: the master's and the slave's
    close-ups side by side, :mod:`twin.render.views`; else one scene camera as defined),
    force arrows over them (:mod:`twin.render.arrows`) and the plot strip under them
    (:mod:`twin.render.strip`; ``plot="none"``: no strip).  ``width`` x ``height`` is the
    whole frame; ``shadows=False`` turns shadow mapping off (about 4x faster on llvmpipe).

    After :meth:`frame`, ``last_arrows`` holds the arrows drawn (with their pixel ends) and
    ``last_panes`` the panes as rendered, before anything is drawn over them.
    """

    def __init__(self, replay, camera: str, width: int, height: int, shadows: bool = True,
                 plot: str = "auto"):
        import mujoco

        from . import views
        from .arrows import ARROW_FRACTION, nice_scale
        from .strip import Strip, choose_kind, strip_height

        self.replay, self.camera, self.width, self.height = replay, camera, width, height
        kind = choose_kind(replay.run, plot)
        if strip_height(height, kind) == 0:
            kind = "none"
        self.pane_height = height - strip_height(height, kind)
        ph = self.pane_height
        times = views.fit_times(replay)
        if camera == SPLIT:
            w0 = width // 2
            widths = (w0, width - w0)
            fitted = views.fit_panes(replay, (widths[0] / ph, widths[1] / ph))
            self.panes = [Pane(PANE_TITLES[v.name], x, w, v.mjv_camera())
                          for v, x, w in zip(fitted, (0, w0), widths, strict=True)]
            self.views = fitted
            extents = {v.name: v.extent for v in fitted}
        else:
            self.panes = [Pane(f"camera {camera}", 0, width, camera)]
            self.views = []
            extents = {name: views.extent(views.sampled_corners(replay, root, times))
                       for name, _, root in views.PANES}
        fm, fs = replay.force_peaks()
        self.scales = {"master": nice_scale(ARROW_FRACTION * extents["master"], fm),
                       "slave": nice_scale(ARROW_FRACTION * extents["slave"], fs)}
        vis = replay.model.vis.global_
        # The offscreen buffer holds the largest pane, and no more: the scene's 1280x720
        # (4x multisampled) buffer costs each render about 10 % more on llvmpipe.
        vis.offwidth = max(p.width for p in self.panes)
        vis.offheight = ph
        for p in self.panes:
            p.renderer = mujoco.Renderer(replay.model, height=ph, width=p.width)
            p.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.strip = None
        if kind != "none":
            self.strip = Strip(replay.run, replay.t_start, replay.t_end, width,
                               height - ph, kind, replay.t_tare)
        self.font = _font(max(10, ph // 26))
        self.small = _font(max(9, ph // 32))
        self.last_arrows, self.last_panes = [], []

    def close(self) -> None:
        for p in self.panes:
            if p.renderer is not None:
                p.renderer.close()
                p.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _arrows(self, forces) -> list:
        from .arrows import Arrow

        out = []
        if forces.master is not None and self.scales["master"] > 0:
            p, f = forces.master
            out.append(Arrow("master", p, f, self.scales["master"],
                             f"{np.linalg.norm(f):.3g} N"))  # hundredths of N: 3 digits
        if forces.slave is not None and self.scales["slave"] > 0:
            p, f = forces.slave
            out.append(Arrow("slave", p, f, self.scales["slave"],
                             f"{np.linalg.norm(f):.1f} N"))
        return out

    def frame(self, t: float) -> np.ndarray:
        """The (height, width, 3) uint8 frame of the logged state at ``t``."""
        from PIL import Image, ImageDraw

        from . import arrows as ar

        rp, ph = self.replay, self.pane_height
        rp.apply(t)
        forces = rp.forces(t)
        img = np.empty((self.height, self.width, 3), np.uint8)
        wanted = self._arrows(forces)
        placed, raw = [], []
        for p in self.panes:
            r = p.renderer
            r.update_scene(rp.data, camera=p.camera)
            raw.append(r.render())  # a new array per call
            img[:ph, p.x:p.x + p.width] = raw[-1]
            proj = ar.Projector.from_scene(r.scene, p.width, ph)
            for a in wanted:
                if a.tail_px is None and ar.place(a, proj, (p.x, 0)):
                    placed.append((a, (p.x, 0, p.x + p.width, ph)))
        if self.strip is not None:
            img[ph:] = self.strip.draw(t)
        im = Image.fromarray(img)
        d = ImageDraw.Draw(im)
        for a, clip in placed:
            rgb = ar.MASTER_RGB if a.kind == "master" else ar.SLAVE_RGB
            ar.draw(d, a, rgb, self.small, max(2, ph // 120), clip)
        self._text(d, t)
        self.last_arrows, self.last_panes = [a for a, _ in placed], raw
        return np.asarray(im)

    def _text(self, d, t: float) -> None:
        from .arrows import MASTER_RGB, SLAVE_RGB, scale_text

        ph = self.pane_height
        for k, p in enumerate(self.panes):
            if k:
                d.line([(p.x, 0), (p.x, ph - 1)], fill=DIVIDER_RGB, width=2)
            _label(d, (p.x + 6, 5), p.title, self.font)
        legend = {"master": [], "slave": []}
        if self.scales["master"] > 0:
            legend["master"].append((f"blue: force rendered, "
                                     f"{scale_text(self.scales['master'])}", MASTER_RGB))
        else:
            legend["master"].append(("no force rendered in this run", MASTER_RGB))
        if self.scales["slave"] > 0:
            note = " (taring)" if t < self.replay.t_tare else ""
            legend["slave"].append((f"red: F/T, tared, {scale_text(self.scales['slave'])}"
                                    f"{note}", SLAVE_RGB))
        for k, p in enumerate(self.panes):
            # Split: each pane its robot's arrow; one camera: both legends in the pane.
            lines = legend[self.views[k].name] if self.views else legend["master"] + legend["slave"]
            y = ph - 5
            for text, rgb in reversed(lines):
                box = d.textbbox((0, 0), text, font=self.small)
                y -= box[3] - box[1] + 6
                _label(d, (p.x + 6, y), text, self.small, rgb)
        stamp = f"t = {t:6.2f} s"
        box = d.textbbox((0, 0), stamp, font=self.font)
        _label(d, (self.width - (box[2] - box[0]) - 10, 5), stamp, self.font)


def _label(d, xy, text, font, rgb=(255, 255, 255)) -> None:
    """``text`` at ``xy`` on a dark box (not pure black: black is the sky's colour)."""
    from .arrows import LABEL_BOX_RGB

    x, y = xy
    box = d.textbbox((x, y), text, font=font)
    d.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=LABEL_BOX_RGB)
    d.text((x, y), text, fill=rgb, font=font)


class Mp4Writer:
    def __init__(self, path: Path, fps: float):
        import imageio.v2 as iio

        self._w = iio.get_writer(str(path), format="FFMPEG", mode="I", fps=fps,
                                 codec="libx264", macro_block_size=16, quality=7)

    def append(self, frame):
        self._w.append_data(frame)

    def close(self):
        self._w.close()


class GifWriter:
    """Animated GIF via Pillow: frames are kept palette-quantized (~W*H bytes each)."""

    def __init__(self, path: Path, fps: float):
        self.path, self.fps, self.frames = path, fps, []

    def append(self, frame):
        from PIL import Image

        self.frames.append(Image.fromarray(frame).quantize(colors=255))

    def close(self):
        if self.frames:
            first, *rest = self.frames
            first.save(self.path, save_all=True, append_images=rest, loop=0,
                       duration=round(1000.0 / self.fps), optimize=False)
        self.frames = []


def contact_sheet(frames: list[np.ndarray], columns: int = 3) -> np.ndarray:
    """The frames tiled row by row, ``columns`` per row (black where a row is short)."""
    n = len(frames)
    cols = min(columns, n)
    rows = -(-n // cols)
    h, w, c = frames[0].shape
    sheet = np.zeros((rows * h, cols * w, c), np.uint8)
    for k, f in enumerate(frames):
        r, q = divmod(k, cols)
        sheet[r * h:(r + 1) * h, q * w:(q + 1) * w] = f
    return sheet


def write_png(path: Path, img: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(img).save(path)
