"""When the F/T sensor's tare ends: the ``/slave/wrench`` samples before it are untared.

The loop tares the sensor once, ``tare_at`` after the start with the slave at rest at its
ready pose, averaging ``TARE_SAMPLES`` ticks (``twin.teleop.kernel``: ``ft_tare_start`` at
``t >= tare_at``; the offset is subtracted from the sample after the window).  Until then
``/slave/wrench`` reads the tool's weight (about 4.2 N along the sensor's z), which is not a
contact force: every metric of the report leaves those samples out, and the plots do not
draw them.

The loop logs the first tared sample as an info event, "slave: F/T sensor tared (N
samples)" (``twin.teleop.loop.FT_TARED_EVENT``); the report takes the first such event.
Logs written before that event existed hold neither number (the scenario record holds the
scenario's parameters; the tare time is the loop's, ``LoopConfig.tare_at``): then the
report reads ``tare_at`` from the scenario parameters when a log carries it, else takes the
loop's default, and the window length in ticks of the log's own period.
"""

from __future__ import annotations

import numpy as np

from twin.hardware.ft_sensor import TARE_SAMPLES

#: The start of the loop's tare event (``twin.teleop.loop.FT_TARED_EVENT``; the report does
#: not import the loop, which imports MuJoCo); tests/test_report.py checks the two agree.
FT_TARED_EVENT = "slave: F/T sensor tared"

#: s, the loop's default ``LoopConfig.tare_at`` (twin/teleop/loop.py), which no scenario
#: overrides; tests/test_report.py checks the two agree.
TARE_AT_DEFAULT = 0.05


def tare_end(run) -> dict:
    """``{"t_s": first tared sample (s), "tare_at_s", "samples", "source"}`` of ``run``.

    From the log's tare event when it has one; else ``t_s = tare_at + TARE_SAMPLES * dt``
    with ``dt`` the median tick period of the log (0.15 s at 1 kHz).  ``source`` says
    which."""
    for t, _, text in run.events():
        if text.startswith(FT_TARED_EVENT):
            n = text[len(FT_TARED_EVENT):].strip(" ()").split(" ")[0]
            samples = int(n) if n.isdigit() else TARE_SAMPLES
            dt = _period(run)
            return {"t_s": float(t), "tare_at_s": float(t) - samples * dt,
                    "samples": samples, "source": "the log's event \"" + text + "\""}
    meta = run.metadata.get("scenario", {}) or {}
    params = meta.get("parameters") or {}
    if isinstance(params.get("tare_at"), int | float):
        tare_at, source = float(params["tare_at"]), "the scenario parameter tare_at"
    else:
        tare_at = TARE_AT_DEFAULT
        source = ("the loop's default tare_at (twin.teleop.loop.LoopConfig; the log does "
                  "not record it)")
    return {"t_s": tare_at + TARE_SAMPLES * _period(run), "tare_at_s": tare_at,
            "samples": TARE_SAMPLES, "source": source}


def _period(run) -> float:
    """The log's median tick period (s); 1 ms for fewer than two samples."""
    t = run.series("/slave/wrench")["t"] if "/slave/wrench" in run.topics else ()
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.001


def tared(t, t_tare: float) -> np.ndarray:
    """Mask of the samples at times ``t`` (s) read after the tare (1e-9 s slack for the
    float sum of the tick times)."""
    return np.asarray(t) >= t_tare - 1e-9
