"""Force arrows drawn over a rendered pane: projected from the world, scaled, labelled in N.

An arrow is a world-frame segment, tail at the point of application and length
``scale * |F|`` (m), projected through the pane's camera and drawn with Pillow *over* the
rendered image, so the robot never hides it (pressing on the table, the F/T reading points
up along the tool shaft, inside the geometry).  A force along the line of sight is
foreshortened; its label still gives the magnitude.

The scale is per run and per arrow (:func:`nice_scale`): the largest logged force of that
arrow maps to at most :data:`ARROW_FRACTION` of the fitted robot's extent, rounded down to
1, 2, 2.5 or 5 x 10^k m/N so the legend reads plainly ("25 cm per N").  Within a run an
arrow's length is proportional to the force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The largest force of a run draws an arrow at most this fraction of the robot's extent
#: (the largest side of its bounding box over the run): long enough to read, short enough
#: to stay in the pane (a chosen value, not a measured one).
ARROW_FRACTION = 0.6
STEPS = (5.0, 2.5, 2.0, 1.0)
MASTER_RGB = (40, 110, 255)
SLAVE_RGB = (255, 50, 25)
OUTLINE_RGB = (20, 20, 20)
LABEL_BOX_RGB = (25, 25, 30)  # not pure black: tests look for black (sky) pixels
#: Projected arrows shorter than this (px) are drawn as a dot with the label.
MIN_PIXELS = 2.0


def nice_scale(length: float, force: float) -> float:
    """The largest 1/2/2.5/5 x 10^k m/N scale at which ``force`` (N) draws at most
    ``length`` (m); 0 when there is no force to draw."""
    if not (force > 0 and math.isfinite(force) and length > 0):
        return 0.0
    raw = length / force
    k = math.floor(math.log10(raw))
    for m in STEPS:
        if m * 10.0**k <= raw * (1 + 1e-12):
            return m * 10.0**k
    return 10.0**k  # unreachable: 1 x 10^k <= raw by the choice of k


def scale_text(scale: float) -> str:
    """``scale`` (m/N) as a legend ("2 cm per N", "50 mm per N", "0.5 m per N")."""
    for unit, f in (("m", 1.0), ("cm", 100.0), ("mm", 1000.0)):
        v = scale * f
        if v >= 1.0 - 1e-9:
            return f"{v:g} {unit} per N"
    return f"{scale * 1000:g} mm per N"


@dataclass
class Projector:
    """Pinhole projection of the renderer's scene camera onto a ``width`` x ``height``
    pane (pixel origin top left); built after ``update_scene`` from ``mjvScene.camera``."""

    pos: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    right: np.ndarray
    near: float
    center: float
    bottom: float
    top: float
    width: int
    height: int

    @classmethod
    def from_scene(cls, scene, width: int, height: int) -> Projector:
        cams = [scene.camera[0], scene.camera[1]]  # mjr_render uses their average
        pos = np.mean([c.pos for c in cams], axis=0)
        fwd = np.mean([c.forward for c in cams], axis=0)
        up = np.mean([c.up for c in cams], axis=0)
        c0 = cams[0]
        return cls(pos, fwd, up, np.cross(fwd, up), float(c0.frustum_near),
                   float(c0.frustum_center), float(c0.frustum_bottom), float(c0.frustum_top),
                   width, height)

    def __call__(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) (x right, y down) and depths (N,) (m, > 0 in front)."""
        rel = np.atleast_2d(np.asarray(points, float)) - self.pos
        z = rel @ self.forward
        zs = np.where(z > 1e-9, z, np.nan)
        u = (rel @ self.right) * self.near / zs
        v = (rel @ self.up) * self.near / zs
        half_h = 0.5 * (self.top - self.bottom)
        half_w = half_h * self.width / self.height  # mjr_render's frustum for frustum_width 0
        nx = (u - self.center) / half_w
        ny = (v - 0.5 * (self.top + self.bottom)) / half_h
        px = np.stack([(nx + 1.0) * 0.5 * self.width, (1.0 - ny) * 0.5 * self.height], -1)
        return px, z


@dataclass
class Arrow:
    """One drawn arrow: world tail and force, its scale, and where it landed (pixels)."""

    kind: str  # "master" or "slave"
    tail: np.ndarray  # world, m
    force: np.ndarray  # world, N
    scale: float  # m/N
    label: str
    tail_px: tuple[float, float] | None = None
    head_px: tuple[float, float] | None = None
    depths: tuple[float, float] | None = None  # m along the line of sight: tail, head

    @property
    def magnitude(self) -> float:
        return float(np.linalg.norm(self.force))

    @property
    def length_px(self) -> float:
        if self.tail_px is None or self.head_px is None:
            return 0.0
        return float(math.dist(self.tail_px, self.head_px))


def place(arrow: Arrow, project: Projector, offset=(0, 0)) -> bool:
    """Project ``arrow`` through ``project``; set its pixel ends (shifted by ``offset``, the
    pane's top-left corner in the frame).  False when the tail is behind the camera or
    outside the pane."""
    pts, z = project(np.stack([arrow.tail, arrow.tail + arrow.scale * arrow.force]))
    if not (np.all(np.isfinite(pts)) and np.all(z > 0)):
        return False
    tx, ty = pts[0]
    if not (0 <= tx < project.width and 0 <= ty < project.height):
        return False
    ox, oy = offset
    arrow.tail_px = (float(tx + ox), float(ty + oy))
    arrow.head_px = (float(pts[1, 0] + ox), float(pts[1, 1] + oy))
    arrow.depths = (float(z[0]), float(z[1]))
    return True


def draw(draw_ctx, arrow: Arrow, rgb, font, width_px: int, clip) -> None:
    """Draw a placed ``arrow`` (shaft, head, outline, label) with a Pillow ``ImageDraw``;
    ``clip`` = (x0, y0, x1, y1), the pane, keeps the label inside it."""
    (tx, ty), (hx, hy) = arrow.tail_px, arrow.head_px
    length = math.hypot(hx - tx, hy - ty)
    w = max(2, int(width_px))
    if length >= MIN_PIXELS:
        ux, uy = (hx - tx) / length, (hy - ty) / length
        head = min(4.0 * w, 0.45 * length)
        bx, by = hx - head * ux, hy - head * uy  # base of the head
        nx, ny = -uy, ux
        tri = [(hx, hy), (bx + 0.6 * head * nx, by + 0.6 * head * ny),
               (bx - 0.6 * head * nx, by - 0.6 * head * ny)]
        draw_ctx.line([(tx, ty), (bx, by)], fill=OUTLINE_RGB, width=w + 2)
        draw_ctx.polygon(tri, fill=rgb, outline=OUTLINE_RGB)
        draw_ctx.line([(tx, ty), (bx, by)], fill=rgb, width=w)
    r = w
    draw_ctx.ellipse((tx - r, ty - r, tx + r, ty + r), fill=rgb, outline=OUTLINE_RGB)
    # Label centred on the arrow's line beyond the head (its edges off the shaft's line),
    # nudged back into the pane.
    box = draw_ctx.textbbox((0, 0), arrow.label, font=font)
    bw, bh = box[2] - box[0] + 6, box[3] - box[1] + 4
    if length >= MIN_PIXELS:
        reach = 0.5 * bw * abs(ux) + 0.5 * bh * abs(uy) + 6
        lx, ly = hx + reach * ux - bw / 2, hy + reach * uy - bh / 2
    else:
        lx, ly = tx + 2 * r, ty - bh - 2 * r
    lx = min(max(lx, clip[0] + 2), clip[2] - bw - 2)
    ly = min(max(ly, clip[1] + 2), clip[3] - bh - 2)
    draw_ctx.rectangle((lx, ly, lx + bw, ly + bh), fill=LABEL_BOX_RGB, outline=rgb)
    draw_ctx.text((lx + 3 - box[0], ly + 2 - box[1]), arrow.label, fill=(255, 255, 255),
                  font=font)
