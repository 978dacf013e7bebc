"""When the F/T sensor's tare ends: the ``/slave/wrench`` samples before it are untared.

The loop tares the sensor once, ``tare_at`` after the start with the slave at rest at its
ready pose, averaging ``TARE_SAMPLES`` ticks (``twin.teleop.kernel``: ``ft_tare_start`` at
``t >= tare_at``; the offset is subtracted from the sample after the window).  Until then
``/slave/wrench`` reads the tool's weight (about 4.2 N along the sensor's z), which is not a
contact force: every metric of the report leaves those samples out, and the plots do not
draw them.

Neither number is in the log (the scenario record holds the scenario's parameters; the tare
time is the loop's, ``twin.teleop.loop.LoopConfig.tare_at``).  The report reads
``tare_at`` from the scenario parameters when a log carries it, else takes the loop's
default, and always the window length in ticks of the log's own period.
"""

from __future__ import annotations

import numpy as np

from twin.hardware.ft_sensor import TARE_SAMPLES

#: s, the loop's default ``LoopConfig.tare_at`` (twin/teleop/loop.py), which no scenario
#: overrides; tests/test_report.py checks the two agree.
TARE_AT_DEFAULT = 0.05


def tare_end(run) -> dict:
    """``{"t_s": first tared sample (s), "tare_at_s", "samples", "source"}`` of ``run``.

    ``t_s = tare_at + TARE_SAMPLES * dt`` with ``dt`` the median tick period of the log
    (0.15 s at 1 kHz); ``source`` says where ``tare_at`` came from."""
    meta = run.metadata.get("scenario", {}) or {}
    params = meta.get("parameters") or {}
    if isinstance(params.get("tare_at"), int | float):
        tare_at, source = float(params["tare_at"]), "the scenario parameter tare_at"
    else:
        tare_at = TARE_AT_DEFAULT
        source = ("the loop's default tare_at (twin.teleop.loop.LoopConfig; the log does "
                  "not record it)")
    t = run.series("/slave/wrench")["t"] if "/slave/wrench" in run.topics else ()
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.001
    return {"t_s": tare_at + TARE_SAMPLES * dt, "tare_at_s": tare_at,
            "samples": TARE_SAMPLES, "source": source}


def tared(t, t_tare: float) -> np.ndarray:
    """Mask of the samples at times ``t`` (s) read after the tare (1e-9 s slack for the
    float sum of the tick times)."""
    return np.asarray(t) >= t_tare - 1e-9
