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
run (it keeps 18 floats a tick: 144 B, 86 MB for a 600 s run at 1 kHz).

The thresholds (each an estimate, with its reason):

- ``PASSIVE_TOL_J`` = 1 mJ: the observer E integrates the products of the F/T noise
  (0.05 N std per axis, twin/hardware/ft_sensor.py) with the port velocities (up to
  0.1 m/s in free motion): a random walk of about sqrt(n) * 0.05 N * 0.1 m/s * 1 ms, 0.9 mJ
  after 30 s at 1 kHz in the worst case where the two ports' noise products do not cancel.
  1 mJ is also 6 % of the energy the contact scenario stores in a press (0.5 * 40 N *
  0.8 mm = 16 mJ), so an architecture that generates a press's worth of energy is caught.
- Stability: over two consecutive windows at the end of the run, each
  ``max(WINDOW_S, ROUND_TRIPS x round trip)`` long (1 s, or three round trips: a loop
  made unstable by its delay oscillates with a period of two to four round trips, so a
  window holds about one period at least; the round trip is ``delay_ms`` plus twice the
  mean ``jitter_ms``).  In contact the windows are the end of the hold as the slave sees
  it (``approach + hold`` plus one way; at most half the hold each): the operator holds
  still there, so the force should be constant and its residual is taken about a straight
  line fitted over each window (a slow creep is no oscillation); elsewhere the scripted
  motion changes over seconds and the residual is taken about a 0.2 s local quadratic
  (``DETREND_S``: a Savitzky-Golay smoother).  The residuals are those of the slave's
  force (``slave_wrench``) and of the mapped master position (not its twist: the
  encoder-quantised rate is 0.06-0.08 m/s RMS of noise while the stylus moves).
  The run is unstable (``stability.reasons``) when:

  - ``non-finite``: a logged value is NaN or infinite;
  - ``watchdog``: the watchdog tripped (``watchdog_trips`` given: it is not in the rows);
  - ``ft-saturated``: a force axis of the F/T reading stayed at one value above half its
    range (``FORCE_RANGE``, 65 N, twin/hardware/ft_sensor.py) for ``FT_FLAT_TICKS`` = 5
    ticks: the noise (0.05 N std, 25 counts) is added before the transducer's clip, so
    only a clipped reading repeats five times (about 1e-8 by chance);
  - ``master-saturated``: the master's motor torques (``/master/joint_state`` effort)
    stayed at the limit the renderer scales within (the drive's reachable torque,
    ``min(stall, kt * max current)``, as twin.teleop.loop sets it) for more than
    ``MASTER_SAT_TICKS`` = 50 consecutive ticks: the force asked of the master was out of
    its range for longer than an impact or a passivity controller's pulse (measured: runs
    of 1-31 ticks; the wave's free-motion drag at 50 ms holds it there for 22 s);
  - ``position-error``: the slave strayed more than ``POSITION_ERROR_BOUND_M`` = 0.1 m
    from the mapped master (over twice the scripted 40 mm amplitudes);
  - ``oscillation``: the last window's force residual RMS is above
    ``max(FORCE_OSC_FLOOR_N, FORCE_OSC_REL x |mean force|)`` (1 N: the stable zero-delay
    contact and free-motion runs measure 0.23-0.76 N, the F/T noise, its resolution and
    the force steps of the master's stiction; 15 % of the held force: above the residual
    of those steps about a line, measured up to 10 % (tdpa with jitter: 4-5 N steps on
    12 N), below the sustained swings, 40 % and more), or the master position's above
    ``POSITION_OSC_BOUND_M`` = 0.2 mm (stable runs: 0.014-0.042 mm), and it is not
    decaying: no smaller than ``DECAY`` = 0.5 times the window before's (a settling
    transient is stable: the direct loop at 500 ms rings once after the press and
    settles within 3 s, measured with a 10 s hold);
  - ``growth``: the position error RMS or (outside the hold) the force residual RMS grew
    more than ``GROWTH_BOUND`` = 2x from the window before while above its floor
    (``GROWTH_FLOOR_M`` 5 mm, ``GROWTH_FLOOR_N`` 0.2 N = 4x the F/T noise std).  In the
    hold a stiction step of the master, in the last window only, grows the residual about
    a line from the noise without any runaway; a growing oscillation there is caught by
    the bound above.
- Held transparency (contact only; ``transparency_held``): the secant stiffnesses from
  the contact's first sample (force above ``CONTACT_FORCE_N``) to the mean over the
  stability window at the end of the hold, at the slave (sensed force against the tool's
  penetration) and at the master (the displayed force one way later against the master's
  penetration from where it was one way earlier); robust to the delay, which makes the
  loading slope below meaningless (the force arrives after the master has moved: the
  slope is negative or huge) and to the wave's drag noise.
- Transparency (contact only): the loading samples are those before the force's peak with
  the force between ``CONTACT_FORCE_N`` = 2 N (40x the F/T noise std) and 90 % of the peak
  (the hold's plateau, where neither force nor penetration moves, is left out); stiffness =
  the least-squares slope (with intercept) of force against penetration.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from twin.log.resolution import QUANTUM

__all__ = ["network_measures", "NetworkMeter", "SETTINGS", "PASSIVE_TOL_J",
           "with_watchdog"]

PASSIVE_TOL_J = 1e-3
WINDOW_S = 1.0
ROUND_TRIPS = 3.0
DETREND_S = 0.2
FORCE_OSC_FLOOR_N = 1.0
FORCE_OSC_REL = 0.15
DECAY = 0.5
FT_FLAT_TICKS = 5
MASTER_SAT_TICKS = 50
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
            "wave_b", "wave_b_rot", "wave_filter_hz", "wave_match", "wave_match_rot",
            "wave_b_axial", "wave_match_axial",
            "drift_gain", "velocity_filter_hz", "tdpa_deadband")

# The compact columns kept per tick, in this order: t, master position in {B} (3), slave
# tool position in {0} (3), master_wrench f (3), slave_wrench f (3), E, the F/T force
# reading (3), then one derived: the master's torque over its limit (max over motors).
_FIELDS = (("t", None, 0, 1), ("pm", "/master/pose", "pose.position", 3),
           ("ps", "/slave/pose", "pose.position", 3),
           ("fm", "/network", "master_wrench", 3), ("fs", "/network", "slave_wrench", 3),
           ("E", "/network", "energy", 1), ("ft", "/slave/wrench", "force", 3))
_WIDTH = sum(f[3] for f in _FIELDS) + 1


def _columns(layout) -> tuple[np.ndarray, np.ndarray]:
    """(the compact columns' indices in a row of ``layout``, the master's motor torques')."""
    cols = []
    for _, topic, name, width in _FIELDS:
        first = 0 if topic is None else layout.column(topic, name)
        cols.extend(range(first, first + width))
    tau = layout.column("/master/joint_state", "effort")
    return np.asarray(cols, dtype=np.intp), np.arange(tau, tau + 7, dtype=np.intp)


@lru_cache(maxsize=1)
def master_torque_limit() -> np.ndarray:
    """The torque (N m) each master motor can make through its drive, A1..A7: the limit
    the renderer scales the torques within (twin.teleop.loop: ``min(stall, kt * max
    current)`` of the default motors and drives, Table 4.2 and §4.2.3)."""
    from twin.hardware import DriveBank, MotorBank

    m, d = MotorBank.master(), DriveBank.master()
    return np.minimum(m.stall_torque, m.kt * d.max_current)


_HALF_QUANTUM = QUANTUM / 2  # N m


def _compact(rows: np.ndarray, cols: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The compact columns of ``rows`` (k, width), transposed: (_WIDTH, k)."""
    out = np.empty((_WIDTH, len(rows)))
    out[:-1] = rows.take(cols[0], axis=1).T
    # half a quantum added: a log's rows (and a study's RowsSink's) are rounded to 2**-24 N m
    # (twin.log.resolution), so a torque at its limit may come back that much below it
    out[-1] = np.max((np.abs(rows.take(cols[1], axis=1)) + _HALF_QUANTUM)
                     / master_torque_limit(), axis=1)
    return out


def _split(cT: np.ndarray) -> dict:
    """The compact columns, transposed (one contiguous row per column): (3, n) arrays."""
    out, i = {}, 0
    for key, _, _, width in _FIELDS:
        out[key] = cT[i] if width == 1 else cT[i:i + width]
        i += width
    out["tau_ratio"] = cT[i]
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


def round_trip_s(params: dict) -> float:
    """The mean round trip (s): ``delay_ms`` plus the mean jitter each way."""
    return (float(params.get("delay_ms", 0.0)) + 2.0 * float(params.get("jitter_ms", 0.0))) \
        * 1e-3


def _window(t: np.ndarray, params: dict, start: float) -> tuple[slice, slice, bool]:
    """Sample ranges of the stability window and of the window before it, and whether
    they lie in the contact's hold (module docstring: each ``max(WINDOW_S, ROUND_TRIPS x
    round trip)`` long, at most half the hold, or half of what follows ``start``): the end
    of the hold as the slave sees it when the run reaches it, else the run's end."""
    rt = round_trip_s(params)
    w = max(WINDOW_S, ROUND_TRIPS * rt)
    end = float(t[-1]) - 0.5 * DETREND_S  # the detrending needs half a window after
    held = False
    if "approach" in params and "hold" in params:
        approach, hold = float(params["approach"]), float(params["hold"])
        hold_end = approach + hold + 0.5 * rt
        if hold > 0 and hold_end <= float(t[-1]):
            end, held, w = hold_end, True, min(w, 0.5 * hold)
            start = max(start, approach + 0.5 * rt)
    w = max(0.0, min(w, 0.5 * (end - start)))
    i0, i1, i2 = np.searchsorted(t, [end - 2 * w, end - w, end], side="right")
    return slice(i1, i2), slice(i0, i1), held


def _line_residual(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The residual of the columns of ``x`` (3, n) about their least-squares line in
    ``t``."""
    if x.shape[1] < 3:
        return x - x.mean(axis=1, keepdims=True) if x.shape[1] else x
    tt = t - t.mean()
    A = np.stack([np.ones_like(tt), tt], axis=1)
    coef, *_ = np.linalg.lstsq(A, x.T, rcond=None)
    return x - (A @ coef).T


def _longest_flat(ft: np.ndarray) -> int:
    """The longest run of ticks (after the first) over which a force axis of the F/T
    reading ``ft`` (3, n) kept one value above half the sensor's range."""
    from twin.hardware.ft_sensor import FORCE_RANGE

    if ft.shape[1] < 2:
        return 0
    return _longest_run(((np.diff(ft, axis=1) == 0)
                         & (np.abs(ft[:, 1:]) > 0.5 * FORCE_RANGE)).any(axis=0))


def _longest_run(flag: np.ndarray) -> int:
    """The longest run of consecutive True in ``flag``."""
    if not flag.any():
        return 0
    edges = np.diff(np.concatenate([[0], flag.astype(np.int8), [0]]))
    return int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max())


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else (1.0 if a == 0 else math.inf)


def _stability(c: dict, e: np.ndarray, params: dict, k0: int, finite: bool,
               dt: float) -> dict:
    """The stability entries of the measures (module docstring): ``oscillation_amplitude``,
    ``growth``, ``stable`` and ``stability`` (its window, bound, saturation counts and
    reasons)."""
    t, pm, fs = c["t"], c["pm_0"], c["fs"]
    n = len(t)
    # a short run's windows start a detrending window after the tare (the tared
    # reading's step from zero is no oscillation)
    last, prev, held = _window(t, params, float(t[k0]) + DETREND_S)
    if held:
        r_f, p_f = (_line_residual(fs[:, sl], t[sl]) for sl in (last, prev))
        r_v = _line_residual(pm[:, last], t[last])
    else:  # detrend only around the two windows (the smoother reaches w/2 beyond them)
        w = max(1, int(round(DETREND_S / dt)))
        lo, hi = max(0, prev.start - w), min(n, last.stop + w)
        osc_f, osc_v = _detrend(fs[:, lo:hi], w), _detrend(pm[:, lo:hi], w)
        L_ = slice(last.start - lo, last.stop - lo)
        r_f, p_f = osc_f[:, L_], osc_f[:, prev.start - lo:prev.stop - lo]
        r_v = osc_v[:, L_]
    amp_f, amp_v, f_prev = _norm_rms(r_f), _norm_rms(r_v), _norm_rms(p_f)
    f_mean = float(np.linalg.norm(fs[:, last].mean(axis=1))) if last.stop > last.start \
        else float("nan")
    bound = max(FORCE_OSC_FLOOR_N, FORCE_OSC_REL * f_mean) if math.isfinite(f_mean) \
        else FORCE_OSC_FLOOR_N
    err_last, err_prev = _norm_rms(e[:, last]), _norm_rms(e[:, prev])
    g_e, g_f = _ratio(err_last, err_prev), _ratio(amp_f, f_prev)
    e_last = e[:, last]
    e_max = float(np.sqrt(np.max(np.einsum("ij,ij->j", e_last, e_last)))) \
        if e_last.shape[1] else float("nan")
    flat = _longest_flat(c["ft"][:, k0:])
    sat = _longest_run(c["tau_ratio"] >= 1.0 - 1e-9)
    decaying = amp_f < DECAY * f_prev
    checks = (("non-finite", not finite),
              ("ft-saturated", flat >= FT_FLAT_TICKS),
              ("master-saturated", sat > MASTER_SAT_TICKS),
              ("position-error", not e_max < POSITION_ERROR_BOUND_M),
              ("oscillation", not decaying and (not amp_f < bound
                                                or not amp_v < POSITION_OSC_BOUND_M)),
              ("growth", (g_e > GROWTH_BOUND and err_last > GROWTH_FLOOR_M)
               or (not held and g_f > GROWTH_BOUND and amp_f > GROWTH_FLOOR_N)))
    reasons = [name for name, bad in checks if bad]
    return {"oscillation_amplitude": {"force_N": amp_f, "master_position_m": amp_v},
            "growth": {"position_error": g_e, "force_oscillation": g_f},
            "stable": not reasons,
            "stability": {"window_s": float(t[last.stop - 1] - t[last.start])
                          if last.stop > last.start else 0.0, "in_hold": held,
                          "force_mean_N": f_mean, "force_bound_N": bound,
                          "force_residual_before_N": f_prev,
                          "ft_flat_ticks": flat, "master_saturated_ticks": sat,
                          "reasons": reasons}}


def with_watchdog(measures: dict, watchdog_trips: int) -> dict:
    """``measures`` (the ``network`` dict) with the run's watchdog trips (the summary's
    ``watchdog_trips``: not in the rows); a trip makes the run unstable."""
    out = dict(measures)
    st = dict(out.get("stability") or {})
    st["watchdog_trips"] = int(watchdog_trips)
    if watchdog_trips and "watchdog" not in st.get("reasons", []):
        st["reasons"] = list(st.get("reasons", [])) + ["watchdog"]
        out["stable"] = False
    out["stability"] = st
    return out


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


def _secant(force: np.ndarray, penetration: np.ndarray, f0: float, x0: float
            ) -> float | None:
    """The secant stiffness (N/m) from the contact's first sample (force ``f0`` N at
    penetration ``x0`` m) to the mean of ``force`` over the mean of ``penetration``
    (both along the table's inward normal); None when it did not penetrate further."""
    if not len(force):
        return None
    dx = float(np.mean(penetration)) - float(x0)
    return (float(np.mean(force)) - float(f0)) / dx if dx > 0 else None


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
               stability={"reasons": ["no rows"]},
               transparency=None, stiffness_perceived_N_m=None,
               stiffness_environment_N_m=None, transparency_held=None,
               stiffness_held_perceived_N_m=None, stiffness_held_environment_N_m=None,
               passive_tol_J=PASSIVE_TOL_J)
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
    c["pm_0"] = pm
    res.update(_stability(c, e, params, k0, finite, dt))
    if _is_contact(params, scenario) and finite:
        # along +z0 (the table's normal): displayed force = -master_wrench_z against the
        # master's penetration, sensed force = -slave_wrench_z against the slave's; over
        # the contact only: from the first to the last sensed force above CONTACT_FORCE_N
        # at the slave, and that span one way later at the master (where the force
        # arrives); outside it the master feels no contact (wave drag, noise)
        on = np.flatnonzero(-fs[2] > CONTACT_FORCE_N)
        if len(on):
            one_way = (0.5 * float(params.get("delay_ms", 0.0))
                       + float(params.get("jitter_ms", 0.0))) * 1e-3
            a, b = np.searchsorted(t, [t[on[0]] + one_way, t[on[-1]] + one_way])
            ws, wm = slice(on[0], on[-1] + 1), slice(a, b + 1)
            k_p = _stiffness(-fm[2, wm], -(pm[2, wm] - pm[2, 0]))
            k_e = _stiffness(-fs[2, ws], -(ps[2, ws] - ps[2, 0]))
            res["stiffness_perceived_N_m"], res["stiffness_environment_N_m"] = k_p, k_e
            if k_p is not None and k_e is not None and k_e != 0:
                res["transparency"] = k_p / k_e
            # the held (secant) stiffness: from the first sample of the contact (force
            # above CONTACT_FORCE_N at the slave; at the master one way later, where the
            # force arrives, against the master's position one way earlier, the motion
            # that made it) to the mean over the stability window at the end of the hold
            if res["stability"].get("in_hold"):
                i0, i1 = np.searchsorted(t, [t[on[0]] - one_way, t[on[0]] + one_way])
                last = _window(t, params, float(t[k0]) + DETREND_S)[0]
                a2, b2 = np.searchsorted(t, [t[last.start] + one_way,
                                             t[last.stop - 1] + one_way])
                held_m = slice(a2, max(a2 + 1, b2))
                k_hs = _secant(-fs[2, last], -ps[2, last], -fs[2, on[0]], -ps[2, on[0]])
                k_hm = _secant(-fm[2, held_m], -pm[2, held_m], -fm[2, min(i1, n - 1)],
                               -pm[2, i0])
                res["stiffness_held_perceived_N_m"] = k_hm
                res["stiffness_held_environment_N_m"] = k_hs
                if k_hm is not None and k_hs:
                    res["transparency_held"] = k_hm / k_hs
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
        (``force_N``, ``master_position_m``: residual RMS over the stability window),
        ``growth`` (last window over the one before: ``position_error``,
        ``force_oscillation``), ``stable``, ``stability`` (``window_s``, ``in_hold``,
        ``force_mean_N``, ``force_bound_N``, ``force_residual_before_N``,
        ``ft_flat_ticks``, ``master_saturated_ticks``, ``reasons``: the failed checks,
        empty when stable), ``transparency`` (None outside contact),
        ``stiffness_perceived_N_m``, ``stiffness_environment_N_m`` (N/m), and the held
        ones: ``transparency_held``, ``stiffness_held_perceived_N_m``,
        ``stiffness_held_environment_N_m``.  Undefined values are None.
    """
    rows = np.asarray(rows, dtype=float)
    return _measures(_compact(rows, _columns(layout)), params, scenario)


class NetworkMeter:
    """``network_measures`` of the rows fed block by block during a run.

    ``update(rows)`` copies the 17 columns the measures need (and the master's torque
    ratio) into a buffer of its own (the loop reuses its row buffer), transposed as the
    measures read them, doubling it when full; ``summary()`` returns what
    ``network_measures`` returns over every row fed (``with_watchdog`` applied when given
    the run's watchdog trips).
    """

    def __init__(self, layout, params: dict, scenario: str | None = None,
                 capacity: int = 8192) -> None:
        self._cols = _columns(layout)
        self._params, self._scenario = params, scenario
        self._buf = np.empty((_WIDTH, max(1, int(capacity))))
        self._n = 0

    def update(self, rows: np.ndarray) -> None:
        """Keep the needed columns of ``rows`` (k, width)."""
        k = len(rows)
        if self._n + k > self._buf.shape[1]:
            grown = np.empty((self._buf.shape[0], max(2 * self._buf.shape[1], self._n + k)))
            grown[:, :self._n] = self._buf[:, :self._n]
            self._buf = grown
        self._buf[:, self._n:self._n + k] = _compact(rows, self._cols)
        self._n += k

    def summary(self, watchdog_trips: int | None = None) -> dict:
        m = _measures(self._buf[:, :self._n], self._params, self._scenario)
        return m if watchdog_trips is None else with_watchdog(m, watchdog_trips)
