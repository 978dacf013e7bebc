"""The network section's numbers: a run through the channel (issue 11), from ``/network``.

A run is a *network run* (:func:`is_network_run`) when its log has the ``/network`` topic
and its scenario parameters name an ``architecture`` with a channel that is not the ideal
one: ``architecture`` other than ``direct``, or ``delay_ms``, ``jitter_ms`` or ``loss``
above 0, or ``send_period_ms`` longer than the log's tick.  A direct run through the ideal
channel is today's run (the spec's 1e-12 parity), so its page stays as it was; a log
written before the topic existed has no ``/network`` and no section either.

Everything is in the slave's units and base frame {0} (``twin.log.ticks`` ``/network``):
positions m, forces N, energies J, ages s.  The master's stylus pose (``/master/pose``,
{B}) is mapped into {0} by ``twin.controllers.mapping.TeleopMap(scale)`` (the slave's
ready pose plus ``scale R_map`` times the displacement from the master's home).

The numbers are what the figures draw, computed here from the columns; the measures of the
study (``twin.study.measures.network_measures``) take their place in :func:`measures` once
that module is in main.
"""

from __future__ import annotations

import math

import numpy as np

from twin.controllers.mapping import TeleopMap

from .metrics import CONTACT_FORCE_MIN, LAG_MAX, LAG_MIN_MOTION, _f, _series, lag_xcorr

#: J: the passivity observer's tolerance, passive while ``E(t) >= -ENERGY_TOL_J``: the
#: study's ``PASSIVE_TOL_J`` (twin.study.measures, whose docstring gives the estimate: the
#: F/T noise's random walk through the port powers over a 30 s run, 0.9 mm at most; 6 % of
#: the 16 mJ a contact press stores), taken from there once that module is in main.
ENERGY_TOL_J = 1e-3
#: The LoopConfig default of ``position_scale`` (twin/teleop/loop.py), for a scenario that
#: does not set it (contact, force-feedback); the report does not import the loop (MuJoCo),
#: tests/test_report_network.py checks the two agree.
POSITION_SCALE_DEFAULT = 1.0
#: The channel parameters that make a run a network run when above 0 (see the docstring).
CHANNEL_KEYS = ("delay_ms", "jitter_ms", "loss")
#: The settings copied into the measures, when the run's parameters have them.
SETTINGS = ("architecture", "delay_ms", "jitter_ms", "loss", "burst", "send_period_ms",
            "wave_b", "wave_b_rot", "wave_filter_hz", "drift_gain", "velocity_filter_hz")
#: Fewest loading samples for a stiffness fit; the loading ends at this part of the peak
#: force (the hold's plateau, where neither force nor penetration moves, is left out: the
#: study's rule, twin.study.measures LOADING_TOP).
FIT_MIN_SAMPLES = 10
LOADING_TOP = 0.9


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _tick(run) -> float:
    t = run.rows()[:, 0]
    return float(np.median(np.diff(t))) if len(t) > 1 else math.nan


def is_network_run(run, params: dict) -> bool:
    """Whether ``run`` goes through a channel that is not the ideal one (module docstring)."""
    if "/network" not in run.topics or "architecture" not in params:
        return False
    if params["architecture"] != "direct":
        return True
    if any(_num(params.get(k, 0.0)) > 0 for k in CHANNEL_KEYS):
        return True
    period = _num(params.get("send_period_ms", 0.0)) * 1e-3
    return bool(period > _tick(run) * (1 + 1e-6))


def master_in_slave_base(p_B: np.ndarray, scale: float) -> np.ndarray:
    """Positions (N, 3) m of the stylus in {B} mapped into {0}: the position part of
    ``TeleopMap(scale).master_to_slave`` (the orientation is not needed), for every row."""
    tm = TeleopMap(scale)
    return tm.T_slave_ready[:3, 3] + scale * (p_B - tm.T_master_home[:3, 3]) @ tm.R_map.T


def loading(pen: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Mask of the loading samples: before the force's peak, the force between
    CONTACT_FORCE_MIN and LOADING_TOP times the peak, both values finite."""
    ok = np.isfinite(pen) & np.isfinite(force)
    m = np.zeros(len(force), bool)
    if not ok.any():
        return m
    k = int(np.argmax(np.where(ok, force, -np.inf)))
    m[:k + 1] = ok[:k + 1] & (force[:k + 1] >= CONTACT_FORCE_MIN) & \
        (force[:k + 1] <= LOADING_TOP * force[k])
    return m


def stiffness_fit(pen: np.ndarray, force: np.ndarray) -> dict | None:
    """Least-squares line ``force = k pen + c`` over the loading samples (:func:`loading`):
    ``{"k_N_m", "c_N", "samples", "pen_range_m"}``, None with fewer than FIT_MIN_SAMPLES or
    no spread of penetration."""
    m = loading(pen, force)
    if m.sum() < FIT_MIN_SAMPLES or np.ptp(pen[m]) <= 0:
        return None
    k, c = np.polyfit(pen[m], force[m], 1)
    return {"k_N_m": _f(k), "c_N": _f(c), "samples": int(m.sum()),
            "pen_range_m": [_f(pen[m].min()), _f(pen[m].max())]}


def arrays(run, params: dict) -> dict | None:
    """The series the section draws, at the full rate (``t`` s; (N, k) arrays), or None
    without ``/network``."""
    net = _series(run, "/network")
    if net is None:
        return None
    out = {"t": net["t"], "E": net["energy"][:, 0], "int_Pm": net["energy"][:, 1],
           "int_Ps": net["energy"][:, 2], "dissipated": net["dissipated"],
           "age": net["age"], "arrived": net["arrived"],
           "f_master": net["master_wrench"][:, :3], "f_slave": net["slave_wrench"][:, :3]}
    mp, sp = _series(run, "/master/pose"), _series(run, "/slave/pose")
    if mp is not None and sp is not None:
        scale = _num(params.get("position_scale", POSITION_SCALE_DEFAULT))
        out["p_master"] = master_in_slave_base(mp["pose.position"], scale)
        out["p_slave"] = sp["pose.position"]
    if "table_height" in params and "p_master" in out:  # contact: penetrations, forces on +z
        h = _num(params["table_height"])
        out["table_height_m"] = h
        out["pen_master"] = h - out["p_master"][:, 2]
        out["pen_slave"] = h - out["p_slave"][:, 2]
        out["f_displayed_z"] = -out["f_master"][:, 2]
        out["f_sensed_z"] = -out["f_slave"][:, 2]
    return out


def _lag(a: dict, params: dict) -> float | None:
    """s: the median over the axes the master moves (std >= LAG_MIN_MOTION) of the slave's
    lag behind the mapped master (``twin.report.metrics.lag_xcorr``), searched over
    LAG_MAX plus the one-way delay and the mean jitter, on the samples before the first
    contact (|F_s| > CONTACT_FORCE_MIN): in contact the table, not the lag, holds the tool
    back (the whole run when no longer free stretch than twice the search precedes it)."""
    pm, ps, t = a["p_master"], a["p_slave"], a["t"]
    dt = float(np.median(np.diff(t)))
    extra = (0.5 * _num(params.get("delay_ms", 0.0)) + _num(params.get("jitter_ms", 0.0))) * 1e-3
    search = LAG_MAX + (extra if math.isfinite(extra) else 0.0)
    loud = np.flatnonzero(np.linalg.norm(a["f_slave"], axis=1) > CONTACT_FORCE_MIN)
    if len(loud) and loud[0] * dt > 2 * search:
        pm, ps = pm[:loud[0]], ps[:loud[0]]
    lags = [lag_xcorr(pm[:, i], ps[:, i], dt, search)[0] for i in range(3)
            if np.std(pm[:, i]) >= LAG_MIN_MOTION]
    return float(np.median(lags)) if lags else None


def local_measures(a: dict, params: dict) -> dict:
    """The measures the section shows, from the arrays of :func:`arrays`, with the keys
    of ``twin.study.measures.network_measures`` (the settings at the top level);
    ``stable``, ``oscillation_amplitude`` and ``growth`` are that module's and None here."""
    e_min = float(np.nanmin(a["E"])) if np.isfinite(a["E"]).any() else math.nan
    out = {**{k: params[k] for k in SETTINGS if k in params},
           "energy_min_J": _f(e_min),
           "passive": bool(math.isfinite(e_min) and e_min >= -ENERGY_TOL_J),
           "passive_tol_J": ENERGY_TOL_J,
           "position_rms_m": None, "position_lag_s": None, "force_error_rms_N": None,
           "oscillation_amplitude": None, "growth": None, "stable": None,
           "transparency": None, "stiffness_perceived_N_m": None,
           "stiffness_environment_N_m": None}
    if "p_master" in a:
        e = a["p_slave"] - a["p_master"]
        out["position_rms_m"] = _f(np.sqrt(np.nanmean(np.sum(e * e, axis=1))))
        out["position_lag_s"] = _lag(a, params)
    tared = np.flatnonzero((a["f_slave"] != 0).any(axis=1))  # exactly 0 before the tare
    if len(tared):
        df = (a["f_master"] - a["f_slave"])[tared[0]:]
        out["force_error_rms_N"] = _f(np.sqrt(np.nanmean(np.sum(df * df, axis=1))))
    if "pen_master" in a:
        fm = stiffness_fit(a["pen_master"], a["f_displayed_z"])
        fs = stiffness_fit(a["pen_slave"], a["f_sensed_z"])
        out["stiffness_perceived_N_m"] = fm["k_N_m"] if fm else None
        out["stiffness_environment_N_m"] = fs["k_N_m"] if fs else None
        if fm and fs and fs["k_N_m"]:
            out["transparency"] = _f(fm["k_N_m"] / fs["k_N_m"])
    return out


def measures(run, a: dict, params: dict, scenario: str | None) -> dict:
    """The network measures of ``run`` (the one place to switch to the study's:
    ``network_measures(run.rows(), run.layout, params, scenario)``)."""
    return local_measures(a, params)


def report_extras(a: dict) -> dict:
    """What the page shows beyond the measures: the observer's parts at the end of the run,
    the packets' ages and counts, the tolerance, the stiffness fits (lines drawn)."""
    last = {k: _f(a[k][-1]) for k in ("E", "int_Pm", "int_Ps")}
    age = a["age"]
    out = {"energy_final_J": last["E"], "int_P_master_J": last["int_Pm"],
           "int_P_slave_J": last["int_Ps"],
           "dissipated_J": [_f(a["dissipated"][-1, i]) for i in range(2)],
           "age_mean_s": [_f(np.nanmean(age[:, i])) if np.isfinite(age[:, i]).any() else None
                          for i in range(2)],
           "age_max_s": [_f(np.nanmax(age[:, i])) if np.isfinite(age[:, i]).any() else None
                         for i in range(2)],
           "packets_arrived": [int(np.sum(a["arrived"][:, i] > 0.5)) for i in range(2)]}
    if "pen_master" in a:
        out["fit_perceived"] = stiffness_fit(a["pen_master"], a["f_displayed_z"])
        out["fit_environment"] = stiffness_fit(a["pen_slave"], a["f_sensed_z"])
        out["table_height_m"] = a["table_height_m"]
    return out


def compute(run, params: dict, scenario: str | None = None) -> tuple[dict, dict] | None:
    """``(metrics.json's "network" entry, the arrays the figures draw)`` of a network run,
    None for any other."""
    if not is_network_run(run, params):
        return None
    a = arrays(run, params)
    if a is None or not len(a["t"]):
        return None
    m = {**measures(run, a, params, scenario), **report_extras(a)}
    for key, name, pen, force in (("fit_perceived", "stiffness_perceived_N_m", "pen_master",
                                   "f_displayed_z"),
                                  ("fit_environment", "stiffness_environment_N_m",
                                   "pen_slave", "f_sensed_z")):
        fit, k = m.get(key), m.get(name)
        if fit and k is not None and k != fit["k_N_m"]:  # the line drawn: the measure's
            x, f = a[pen], a[force]  # slope, through the mean of the loading samples
            sel = loading(x, f)
            fit.update(k_N_m=k, c_N=_f(np.mean(f[sel] - k * x[sel])))
    return m, a
