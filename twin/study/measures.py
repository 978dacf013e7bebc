"""The network measures of one teleoperation run, from its full-rate tick rows.

Everything is in the slave's units and base frame {0} (the ``/network`` topic's convention,
docs/network.md): the master's stylus position is mapped into {0} by the run's
``twin.controllers.mapping.TeleopMap`` (position scale applied), and both port wrenches are
"the wrench put in" at that port (``master_wrench``: minus the displayed wrench scaled back
to slave units; ``slave_wrench``: the wrench the slave puts on the environment), so a
transparent network has ``master_wrench == slave_wrench`` and the slave position equals the
mapped master position.

``network_measures(rows, layout, params)`` computes the dict the run summary carries under
``network``; ``NetworkMeter`` gives the same dict from the rows fed block by block during a
run (it keeps 14 floats a tick: 112 B, 67 MB for a 600 s run at 1 kHz).

The thresholds (each an estimate, with its reason):

- ``PASSIVE_TOL_J`` = 1 mJ: the observer E integrates the products of the F/T noise
  (0.05 N std per axis, twin/hardware/ft_sensor.py) with the port velocities (up to
  0.1 m/s in free motion): a random walk of about sqrt(n) * 0.05 N * 0.1 m/s * 1 ms, 0.9 mJ
  after 30 s at 1 kHz in the worst case where the two ports' noise products do not cancel.
  1 mJ is also 6 % of the energy the contact scenario stores in a press (0.5 * 40 N *
  0.8 mm = 16 mJ), so an architecture that generates a press's worth of energy is caught.
- Stability, over ``WINDOW_S`` = 1 s (the last second of the run, or of the contact's hold
  when the run has one: after it the tool leaves the table and a contact limit cycle stops;
  a short run's windows start after the tare): the residual of the slave force and of the
  mapped master position about their local quadratic trend over ``DETREND_S`` = 0.2 s (a
  Savitzky-Golay smoother: the scripted motions change over seconds, the direct loop's
  crossover is 4.5-7 Hz, twin/study/stability.py).  The master's position, not its
  twist: the twist is the encoder-quantised rate, 0.06-0.08 m/s RMS of noise while the
  stylus moves (measured on the zero-delay contact run).  Stable when every logged value is
  finite, the force residual RMS < ``FORCE_OSC_BOUND_N`` = 1 N (2.5 % of the 40 N press;
  measured 0.24-0.48 N on stable zero-delay runs: the F/T noise, resolution and the tool's
  inertial forces), the master position residual RMS < ``POSITION_OSC_BOUND_M`` = 0.2 mm
  (measured 0.014-0.042 mm on those runs; a 0.3 mm oscillation has 0.2 mm RMS), the
  position error stays below ``POSITION_ERROR_BOUND_M`` = 0.1 m (over twice the scripted
  40 mm amplitudes: the slave no longer follows) and neither the position error RMS nor the
  force residual RMS grew more than ``GROWTH_BOUND`` = 2x from the window before to the
  last one while above its floor (``GROWTH_FLOOR_M`` 5 mm, ``GROWTH_FLOOR_N`` 0.2 N = 4x the
  F/T noise std: a growth between two noise levels is no instability).
- Transparency (contact only): the loading samples are those before the force's peak with
  the force between ``CONTACT_FORCE_N`` = 2 N (40x the F/T noise std) and 90 % of the peak
  (the hold's plateau, where neither force nor penetration moves, is left out); stiffness =
  the least-squares slope (with intercept) of force against penetration.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["network_measures", "NetworkMeter", "SETTINGS", "PASSIVE_TOL_J"]

PASSIVE_TOL_J = 1e-3
WINDOW_S = 1.0
DETREND_S = 0.2
FORCE_OSC_BOUND_N = 1.0
POSITION_OSC_BOUND_M = 2e-4
POSITION_ERROR_BOUND_M = 0.1
GROWTH_BOUND = 2.0
GROWTH_FLOOR_M = 5e-3
GROWTH_FLOOR_N = 0.2
CONTACT_FORCE_N = 2.0
LOADING_TOP = 0.9
#: The lag search: 0..1 s, first every 10 ms, then every tick around the best.
LAG_MAX_S, LAG_COARSE_S, LAG_SAMPLES = 1.0, 0.01, 4000

#: The channel and architecture settings copied from the run's parameters (docs/network.md).
SETTINGS = ("architecture", "delay_ms", "jitter_ms", "loss", "burst", "send_period_ms",
            "wave_b", "wave_b_rot", "wave_filter_hz", "drift_gain", "velocity_filter_hz",
            "tdpa_deadband")

# The compact columns kept per tick, in this order: t, master position in {B} (3), slave
# tool position in {0} (3), master_wrench f (3), slave_wrench f (3), E.
_FIELDS = (("t", None, 0, 1), ("pm", "/master/pose", "pose.position", 3),
           ("ps", "/slave/pose", "pose.position", 3),
           ("fm", "/network", "master_wrench", 3), ("fs", "/network", "slave_wrench", 3),
           ("E", "/network", "energy", 1))


def _columns(layout) -> np.ndarray:
    cols = []
    for _, topic, name, width in _FIELDS:
        first = 0 if topic is None else layout.column(topic, name)
        cols.extend(range(first, first + width))
    return np.asarray(cols, dtype=np.intp)


def _split(cT: np.ndarray) -> dict:
    """The compact columns, transposed (one contiguous row per column): (3, n) arrays."""
    out, i = {}, 0
    for key, _, _, width in _FIELDS:
        out[key] = cT[i] if width == 1 else cT[i:i + width]
        i += width
    return out


@lru_cache(maxsize=8)
def _map(scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p_home in {B}, p_ready in {0}, R_map) of ``TeleopMap(scale)``: its position part,
    ``p_0 = p_ready + scale R_map (p_B - p_home)``, applied to many rows at once."""
    from twin.controllers.mapping import TeleopMap

    m = TeleopMap(scale=scale)
    return m.T_master_home[:3, 3].copy(), m.T_slave_ready[:3, 3].copy(), m.R_map.copy()


def mapped_master_position(pm: np.ndarray, scale: float) -> np.ndarray:
    """Master stylus positions ``pm`` (n, 3) in {B} (m) mapped into {0} (slave m):
    the position of ``TeleopMap(scale).master_to_slave`` row by row."""
    return _mapped(np.asarray(pm, float).T, scale).T


def _mapped(pmT: np.ndarray, scale: float) -> np.ndarray:
    home, ready, R = _map(float(scale))
    return ready[:, None] + scale * (R @ (pmT - home[:, None]))


def _norm_rms(v: np.ndarray) -> float:
    """RMS of the norms of the columns of ``v`` (3, n)."""
    return float(np.sqrt(np.einsum("ij,ij->", v, v) / v.shape[1])) if v.shape[1] else \
        float("nan")


def _detrend(x: np.ndarray, w: int) -> np.ndarray:
    """The residual of the columns of ``x`` (3, n) about their local quadratic trend: a
    centred least-squares quadratic over ``w`` samples (a Savitzky-Golay smoother),
    subtracted.  Only the samples a full window from both ends are meaningful."""
    h = max(1, w // 2)
    i = np.arange(-h, h + 1, dtype=float)
    coef = np.linalg.pinv(np.stack([np.ones_like(i), i, i * i], axis=1))[0]
    return np.stack([xi - np.convolve(xi, coef[::-1], mode="same") for xi in x])


def _lag(ps: np.ndarray, pm: np.ndarray, dt: float) -> float | None:
    """The shift tau in [0, LAG_MAX_S] (s) of the mapped master positions ``pm`` (3, n)
    that minimises the RMS of |ps(t) - pm(t - tau)|, over the same samples for every
    shift: every ``LAG_COARSE_S`` first, then every tick around the best.  The RMS is
    taken over at most ``LAG_SAMPLES`` samples evenly spread (the paths are smooth over
    10 ms, and a 600 s run then costs what a 5 s one does)."""
    n = ps.shape[1]
    top = min(int(round(LAG_MAX_S / dt)), n // 2)
    if top < 1:
        return None
    stride = max(1, (n - top) // LAG_SAMPLES)
    a = ps[:, top::stride]

    def cost(s):
        d = a - pm[:, top - s:n - s:stride]
        return float(np.einsum("ij,ij->", d, d))

    step = max(1, int(round(LAG_COARSE_S / dt)))
    best = min(range(0, top + 1, step), key=cost)
    fine = range(max(0, best - step), min(top, best + step) + 1)
    return min(fine, key=cost) * dt


def _window(t: np.ndarray, params: dict, start: float) -> tuple[slice, slice]:
    """Sample ranges of the stability window and of the window before it (both
    ``WINDOW_S`` long, or half of what follows ``start``): the end of the contact's hold
    when the run reaches it, else the run's end."""
    end = float(t[-1]) - 0.5 * DETREND_S  # the detrending needs half a window after
    if "approach" in params and "hold" in params:
        hold_end = float(params["approach"]) + float(params["hold"])
        if hold_end - WINDOW_S >= float(params["approach"]) and hold_end <= end:
            end = hold_end
    w = max(0.0, min(WINDOW_S, 0.5 * (end - start)))
    i0, i1, i2 = np.searchsorted(t, [end - 2 * w, end - w, end], side="right")
    return slice(i1, i2), slice(i0, i1)


def _stiffness(force: np.ndarray, penetration: np.ndarray) -> float | None:
    """Least-squares slope of ``force`` (N) against ``penetration`` (m) over the loading
    samples (force in [CONTACT_FORCE_N, LOADING_TOP * peak], before the peak)."""
    if not len(force) or not np.all(np.isfinite(force)):
        return None
    k_peak = int(np.argmax(force))
    peak = float(force[k_peak])
    if peak < 2 * CONTACT_FORCE_N:
        return None
    f, x = force[:k_peak + 1], penetration[:k_peak + 1]
    sel = (f >= CONTACT_FORCE_N) & (f <= LOADING_TOP * peak)
    if sel.sum() < 3 or np.ptp(x[sel]) <= 0:
        return None
    return float(np.polyfit(x[sel], f[sel], 1)[0])


def _is_contact(params: dict, scenario: str | None) -> bool:
    return scenario == "contact" if scenario is not None else "press_depth" in params


def _finite_or_none(v):
    return None if v is None or not math.isfinite(v) else float(v)


def _measures(cT: np.ndarray, params: dict, scenario: str | None) -> dict:
    out: dict = {k: params[k] for k in SETTINGS if k in params}
    c = _split(cT)
    t = c["t"]
    n = len(t)
    nan = float("nan")
    res = dict(energy_min_J=nan, passive=False, position_rms_m=nan, position_lag_s=None,
               force_error_rms_N=nan, oscillation_amplitude={"force_N": nan,
                                                             "master_position_m": nan},
               growth={"position_error": nan, "force_oscillation": nan}, stable=False,
               transparency=None, stiffness_perceived_N_m=None,
               stiffness_environment_N_m=None, passive_tol_J=PASSIVE_TOL_J)
    if n < 2:
        out.update(res)
        return _json_ready(out)
    E_min = float(np.min(c["E"]))  # NaN if any is
    finite = bool(np.isfinite(cT).all())
    dt = float(np.median(np.diff(t[:1000])))
    pm = _mapped(c["pm"], float(params.get("position_scale", 1.0)))
    ps, fm, fs = c["ps"], c["fm"], c["fs"]
    res["energy_min_J"] = E_min
    res["passive"] = bool(np.isfinite(E_min) and E_min >= -PASSIVE_TOL_J)
    e = ps - pm
    res["position_rms_m"] = _norm_rms(e)
    res["position_lag_s"] = _lag(ps, pm, dt) if finite else None
    # after the tare: slave_wrench is exactly zero until the first tared sample
    tared = (fs != 0.0).any(axis=0)
    k0 = int(tared.argmax()) if tared.any() else 0
    if tared.any():
        res["force_error_rms_N"] = _norm_rms(fm[:, k0:] - fs[:, k0:])
    # a short run's windows start a detrending window after the tare (the step of the
    # force from zero to the tared reading is no oscillation)
    last, prev = _window(t, params, float(t[k0]) + DETREND_S)
    # detrend only around the two windows (the moving average reaches w/2 beyond them)
    w = max(1, int(round(DETREND_S / dt)))
    lo, hi = max(0, prev.start - w), min(n, last.stop + w)
    osc_f = _detrend(fs[:, lo:hi], w)
    osc_v = _detrend(pm[:, lo:hi], w)
    L_, P_ = slice(last.start - lo, last.stop - lo), slice(prev.start - lo, prev.stop - lo)
    amp_f, amp_v = _norm_rms(osc_f[:, L_]), _norm_rms(osc_v[:, L_])
    res["oscillation_amplitude"] = {"force_N": amp_f, "master_position_m": amp_v}
    err_last, err_prev = _norm_rms(e[:, last]), _norm_rms(e[:, prev])
    f_prev = _norm_rms(osc_f[:, P_])
    g_e = err_last / err_prev if err_prev > 0 else (1.0 if err_last == 0 else math.inf)
    g_f = amp_f / f_prev if f_prev > 0 else (1.0 if amp_f == 0 else math.inf)
    res["growth"] = {"position_error": g_e, "force_oscillation": g_f}
    grows = ((g_e > GROWTH_BOUND and err_last > GROWTH_FLOOR_M)
             or (g_f > GROWTH_BOUND and amp_f > GROWTH_FLOOR_N))
    e_last = e[:, last]
    e_max = float(np.sqrt(np.max(np.einsum("ij,ij->j", e_last, e_last)))) \
        if e_last.shape[1] else nan
    res["stable"] = bool(finite and amp_f < FORCE_OSC_BOUND_N and amp_v < POSITION_OSC_BOUND_M
                         and e_max < POSITION_ERROR_BOUND_M and not grows)
    if _is_contact(params, scenario) and finite:
        # along +z0 (the table's normal): displayed force = -master_wrench_z against the
        # master's penetration, sensed force = -slave_wrench_z against the slave's
        k_p = _stiffness(-fm[2], -(pm[2] - pm[2, 0]))
        k_e = _stiffness(-fs[2], -(ps[2] - ps[2, 0]))
        res["stiffness_perceived_N_m"], res["stiffness_environment_N_m"] = k_p, k_e
        if k_p is not None and k_e is not None and k_e != 0:
            res["transparency"] = k_p / k_e
    out.update(res)
    return _json_ready(out)


def _json_ready(d):
    """NaN and infinities as None (the summary is JSON)."""
    if isinstance(d, dict):
        return {k: _json_ready(v) for k, v in d.items()}
    if isinstance(d, float):
        return _finite_or_none(d)
    return d


def network_measures(rows: np.ndarray, layout, params: dict,
                     scenario: str | None = None) -> dict:
    """The ``network`` measures of a run (see the module docstring for each threshold).

    Args:
        rows: the run's tick rows, (n, layout.width), at the loop's rate.
        layout: their ``twin.log.ticks.TickLayout`` (``TELEOP_LAYOUT`` or a log's own).
        params: the run's parameters (``position_scale``, the network settings, the
            contact's ``approach``/``hold``/``press_depth`` when present).
        scenario: the scenario's name; None: contact when ``params`` has ``press_depth``.

    Returns:
        The settings of ``SETTINGS`` present in ``params``, and ``energy_min_J`` (J),
        ``passive``, ``passive_tol_J``, ``position_rms_m`` (m), ``position_lag_s`` (s),
        ``force_error_rms_N`` (N, after the tare), ``oscillation_amplitude``
        (``force_N``, ``master_speed_m_s``: residual RMS over the stability window),
        ``growth`` (last window over the one before: ``position_error``,
        ``force_oscillation``), ``stable``, ``transparency`` (None outside contact),
        ``stiffness_perceived_N_m``, ``stiffness_environment_N_m`` (N/m).  Undefined
        values are None.
    """
    rows = np.asarray(rows, dtype=float)
    c = rows.take(_columns(layout), axis=1)
    return _measures(np.ascontiguousarray(c.T), params, scenario)


class NetworkMeter:
    """``network_measures`` of the rows fed block by block during a run.

    ``update(rows)`` copies the 14 columns the measures need into a buffer of its own (the
    loop reuses its row buffer), transposed as the measures read them, doubling it when
    full; ``summary()`` returns what ``network_measures`` returns over every row fed.
    """

    def __init__(self, layout, params: dict, scenario: str | None = None,
                 capacity: int = 8192) -> None:
        self._cols = _columns(layout)
        self._params, self._scenario = params, scenario
        self._buf = np.empty((len(self._cols), max(1, int(capacity))))
        self._n = 0

    def update(self, rows: np.ndarray) -> None:
        """Keep the needed columns of ``rows`` (k, width)."""
        k = len(rows)
        if self._n + k > self._buf.shape[1]:
            grown = np.empty((self._buf.shape[0], max(2 * self._buf.shape[1], self._n + k)))
            grown[:, :self._n] = self._buf[:, :self._n]
            self._buf = grown
        self._buf[:, self._n:self._n + k] = rows.take(self._cols, axis=1).T
        self._n += k

    def summary(self) -> dict:
        return _measures(self._buf[:, :self._n], self._params, self._scenario)
