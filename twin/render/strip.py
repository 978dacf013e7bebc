"""The plot strip under a replay's panes: the run's signal over time, a cursor at the frame.

Drawn once with Pillow into a ``width`` x ``height`` background (matplotlib would cost 2-3 s
of import and first draw per render, on a 10-30 s budget); each frame copies it and paints
the cursor, a vertical line at the frame's time, and a marker on each curve with numpy.
Time maps linearly to the pixel columns of the axes (:meth:`Strip.column`); each column
shows the minimum-to-maximum range of the samples falling into it, so no peak is lost to
the decimation (30 000 samples onto ~560 columns).

Signals, from the log alone (SI, shown in mm and N):

* ``error`` (position error): ``|/slave/pose - /slave/pose_cmd|`` (the tool point against
  the mapped master command) in mm; when the run smooths the command (``/slave/pose_ref``
  differs from ``pose_cmd``), also ``|/slave/pose - /slave/pose_ref|`` (the controller's
  own error), in grey;
* ``force``: ``|/slave/wrench force|`` (the tared wrist F/T reading, N, left axis) and the
  force the master renders, ``|/master/wrench_cmd force|`` (N, right axis: the force
  scale makes it about 40x smaller).  F/T samples before the tare ends are not drawn
  (``Replay.t_tare``: they read the tool's weight, not a contact);
* ``auto``: ``force`` when the master renders any force (a run with force feedback), else
  ``error``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arrows import MASTER_RGB, SLAVE_RGB

KINDS = ("auto", "error", "force", "none")
#: The cursor's colour (and its markers on the curves): in no curve, so tests can find it.
CURSOR_RGB = (233, 30, 99)
ERROR_RGB = (20, 120, 60)
REF_ERROR_RGB = (120, 120, 120)
BACKGROUND_RGB = (255, 255, 255)
GRID_RGB = (225, 225, 225)
AXIS_RGB = (90, 90, 90)
TEXT_RGB = (30, 30, 30)
#: A strip's share of the frame height (the panes keep the rest).
SHARE = 0.25


#: px: the lowest strip that holds a legend row, axes and a tick row in a legible font;
#: frames under about MIN_HEIGHT / SHARE (188 px: the height rounds to even rows) get none.
MIN_HEIGHT = 48


def strip_height(frame_height: int, kind: str) -> int:
    """Pixel rows of the strip in a frame ``frame_height`` high (even; 0 for ``none`` or a
    frame too low to hold one)."""
    h = 2 * round(SHARE * frame_height / 2)
    return 0 if kind == "none" or h < MIN_HEIGHT else h


@dataclass
class Curve:
    t: np.ndarray  # s
    y: np.ndarray  # display units
    rgb: tuple[int, int, int]
    label: str
    right_axis: bool = False


def _norm_of(run, topic: str, field: str) -> tuple[np.ndarray, np.ndarray] | None:
    if topic not in run.topics:
        return None
    s = run.series(topic)
    if len(s["t"]) == 0 or field not in s:
        return None
    return np.asarray(s["t"], float), np.linalg.norm(np.asarray(s[field], float), axis=1)


def choose_kind(run, kind: str) -> str:
    """Resolve ``auto``: ``force`` when ``/master/wrench_cmd`` is ever nonzero, else
    ``error``."""
    if kind != "auto":
        return kind
    fm = _norm_of(run, "/master/wrench_cmd", "force")
    return "force" if fm is not None and np.nanmax(fm[1]) > 0 else "error"


def curves(run, kind: str, t_tare: float = -np.inf) -> tuple[list[Curve], str, str]:
    """The curves of ``kind`` (``error`` or ``force``; F/T samples before ``t_tare``, s,
    left out), the left and the right axis labels."""
    if kind == "error":
        out, prev = [], None
        act = run.series("/slave/pose") if "/slave/pose" in run.topics else None
        if act is None or len(act["t"]) == 0:
            return [], "mm", ""
        p = np.asarray(act["pose.position"], float)
        for topic, rgb, label, second in (
                ("/slave/pose_cmd", ERROR_RGB, "|slave - master command| (mm)", False),
                ("/slave/pose_ref", REF_ERROR_RGB, "|slave - smoothed reference| (mm)", True)):
            if topic not in run.topics:
                continue
            ref = np.asarray(run.series(topic)["pose.position"], float)
            if len(ref) != len(p):
                continue
            if second and prev is not None and np.array_equal(ref, prev):  # not smoothed
                continue
            out.append(Curve(np.asarray(act["t"], float),
                             1000.0 * np.linalg.norm(p - ref, axis=1), rgb, label))
            prev = ref
        return out, "mm", ""
    out = []
    fs = _norm_of(run, "/slave/wrench", "force")
    if fs is not None:
        keep = fs[0] >= t_tare - 1e-9
        out.append(Curve(fs[0][keep], fs[1][keep], SLAVE_RGB,
                         "|F/T| slave, tared (N, left)"))
    fm = _norm_of(run, "/master/wrench_cmd", "force")
    if fm is not None:
        out.append(Curve(fm[0], fm[1], MASTER_RGB,
                         "|force| rendered by master (N, right)", right_axis=True))
    return out, "N", "N"


def nice_ticks(hi: float, n: int = 4) -> np.ndarray:
    """Ticks 0, s, 2s, ... covering [0, ``hi``] with s = 1, 2 or 5 x 10^k and about ``n``
    intervals; the last tick is >= ``hi``."""
    if not (np.isfinite(hi) and hi > 0):
        return np.array([0.0, 1.0])
    raw = hi / n
    k = np.floor(np.log10(raw))
    step = min(m * 10.0**k for m in (1.0, 2.0, 5.0, 10.0) if m * 10.0**k >= raw * (1 - 1e-9))
    return step * np.arange(int(np.ceil(hi / step - 1e-9)) + 1)


def _tick_text(v: float) -> str:
    return f"{v:g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.1e}"


class Strip:
    """The strip's background and its per-frame cursor.

    Attributes: ``kind`` (``error`` or ``force``), ``image`` (the background, (H, W, 3)
    uint8), ``curves``, ``t0``, ``t1`` (the time axis, s), the axes' pixel box ``x0, x1``
    (columns of ``t0``, ``t1``) and ``y_top, y_bottom``, and ``ylim`` {False: left axis,
    True: right axis} (display units, from 0).
    """

    def __init__(self, run, t0: float, t1: float, width: int, height: int, kind: str,
                 t_tare: float = -np.inf):
        from PIL import Image, ImageDraw

        from .video import _font

        self.kind = choose_kind(run, kind)
        self.t0, self.t1 = float(t0), float(max(t1, t0 + 1e-6))
        self.width, self.height = width, height
        self.curves, left_unit, right_unit = curves(run, self.kind, t_tare)
        font = _font(max(9, height // 11))
        im = Image.new("RGB", (width, height), BACKGROUND_RGB)
        d = ImageDraw.Draw(im)
        line_h = d.textbbox((0, 0), "0.9", font=font)[3] + 3
        has_right = any(c.right_axis for c in self.curves)
        ticks = {}
        for side in (False, True):
            ys = [c.y[np.isfinite(c.y)] for c in self.curves if c.right_axis == side]
            hi = max((float(y.max()) for y in ys if len(y)), default=0.0)
            ticks[side] = nice_ticks(hi)
        tw = max(d.textlength(_tick_text(v), font=font) for v in ticks[False]) + 8
        rw = max(d.textlength(_tick_text(v), font=font) for v in ticks[True]) + 8
        self.x0 = float(round(tw))
        self.x1 = float(width - (round(rw) if has_right else 12))
        self.y_top = float(line_h + 3)
        self.y_bottom = float(height - line_h - 2)
        self.ylim = {s: (0.0, float(ticks[s][-1])) for s in (False, True)}
        self._grid_and_ticks(d, font, ticks, has_right, line_h)
        img = np.asarray(im).copy()
        for c in reversed(self.curves):  # the first curve on top where they coincide
            self._paint(img, c)
        im = Image.fromarray(img)
        d = ImageDraw.Draw(im)
        d.rectangle((self.x0, self.y_top, self.x1, self.y_bottom), outline=AXIS_RGB)
        x = self.x0
        if not self.curves:
            d.text((self.x0 + 4, self.y_top + 2), "no signal in the log", fill=TEXT_RGB,
                   font=font)
        for c in self.curves:  # legend above the axes
            d.line([(x, line_h / 2 + 1), (x + 14, line_h / 2 + 1)], fill=c.rgb, width=2)
            d.text((x + 18, 1), c.label, fill=TEXT_RGB, font=font)
            x += 18 + d.textlength(c.label, font=font) + 14
        self.image = np.asarray(im).copy()

    def _grid_and_ticks(self, d, font, ticks, has_right, line_h) -> None:
        span = self.t1 - self.t0
        n_time = max(2, int((self.x1 - self.x0) // 70))
        tt = nice_ticks(span, n_time)
        for v in tt[tt <= span + 1e-9]:
            x = self.column(self.t0 + v)
            d.line([(x, self.y_top), (x, self.y_bottom)], fill=GRID_RGB)
            text = _tick_text(round(self.t0 + v, 6))
            d.text((x - d.textlength(text, font=font) / 2, self.y_bottom + 2), text,
                   fill=TEXT_RGB, font=font)
        unit = "simulated time (s)"
        d.text((self.x1 - d.textlength(unit, font=font), self.y_bottom + 2), unit,
               fill=TEXT_RGB, font=font, stroke_width=2, stroke_fill=BACKGROUND_RGB)
        for side in (False, True):
            if side and not has_right:
                continue
            rgb = TEXT_RGB if not side else next(c.rgb for c in self.curves if c.right_axis)
            for v in ticks[side]:
                y = self.row(v, side)
                if not side:
                    d.line([(self.x0, y), (self.x1, y)], fill=GRID_RGB)
                text = _tick_text(v)
                x = (self.x0 - 4 - d.textlength(text, font=font)) if not side else self.x1 + 4
                d.text((x, y - line_h / 2), text, fill=rgb, font=font)

    def _paint(self, img: np.ndarray, c: Curve) -> None:
        """Each axes column: the range of the curve's samples in it, joined to the next."""
        ok = np.isfinite(c.y) & (c.t >= self.t0) & (c.t <= self.t1)
        t, y = c.t[ok], c.y[ok]
        if len(t) == 0:
            return
        cols = np.array([self.column(v) for v in (self.t0, self.t1)])
        col = np.round(self.x0 + (t - self.t0) / (self.t1 - self.t0)
                       * (self.x1 - self.x0)).astype(int)
        col = np.clip(col, cols[0], cols[1])
        starts = np.flatnonzero(np.r_[True, np.diff(col) != 0])
        lo = np.minimum.reduceat(y, starts)
        hi = np.maximum.reduceat(y, starts)
        rows_lo = np.array([self.row(v, c.right_axis) for v in hi])  # high value: top row
        rows_hi = np.array([self.row(v, c.right_axis) for v in lo])
        xs = col[starts]
        for k in range(len(xs)):
            a, b = rows_lo[k], rows_hi[k]
            if k + 1 < len(xs):  # join to the next column's range
                a, b = min(a, rows_lo[k + 1]), max(b, rows_hi[k + 1])
            img[a:b + 1, xs[k]] = c.rgb
            if xs[k] + 1 < img.shape[1]:
                img[rows_lo[k]:rows_hi[k] + 1, xs[k] + 1] = c.rgb  # 2 px wide

    def column(self, t: float) -> int:
        """The pixel column of time ``t`` (s) on the axes."""
        f = (float(t) - self.t0) / (self.t1 - self.t0)
        return int(round(self.x0 + min(max(f, 0.0), 1.0) * (self.x1 - self.x0)))

    def row(self, value: float, right_axis: bool = False) -> int:
        """The pixel row of ``value`` (display units) on the left or the right axis."""
        lo, hi = self.ylim[right_axis]
        f = (float(value) - lo) / (hi - lo)
        return int(round(self.y_bottom - min(max(f, 0.0), 1.0) * (self.y_bottom - self.y_top)))

    def value_at(self, curve: Curve, t: float) -> float | None:
        """The curve's latest sample at or before ``t`` (None before its first sample)."""
        i = int(np.searchsorted(curve.t, t + 1e-12, side="right")) - 1
        return None if i < 0 else float(curve.y[i])

    def draw(self, t: float) -> np.ndarray:
        """A copy of the background with the cursor at ``t`` and a marker on each curve."""
        img = self.image.copy()
        x = self.column(t)
        w = max(2, self.width // 320)
        top, bottom = int(self.y_top) + 1, int(self.y_bottom)
        img[top:bottom, max(0, x - w // 2):x - w // 2 + w] = CURSOR_RGB
        r = max(2, self.height // 40)
        for c in self.curves:
            v = self.value_at(c, t)
            if v is None or not np.isfinite(v):
                continue
            y = self.row(v, c.right_axis)
            img[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1] = CURSOR_RGB
        return img
