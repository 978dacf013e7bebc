"""The network section's numbers: a run through the channel (issue 11), from ``/network``.

A run is a *network run* (:func:`is_network_run`) when its log has the ``/network`` topic
and its scenario parameters name an ``architecture`` with a channel that is not the ideal
one: ``architecture`` other than ``direct``, or ``delay_ms``, ``jitter_ms`` or ``loss``
above 0, or ``send_period_ms`` longer than the log's tick.  A direct run through the ideal
channel is today's run (the spec's 1e-12 parity), so its page stays as it was; a log
written before the topic existed has no ``/network`` and no section either.

Everything is in the slave's units and base frame {0} (``twin.log.ticks`` ``/network``):
positions m, forces N, energies J, ages s.  The master's stylus pose (``/master/pose``,
{B}) is mapped into {0} by the position part of
``twin.controllers.mapping.TeleopMap(scale).master_to_slave`` (the slave's ready pose plus
``scale R_map`` times the displacement from the master's home), the study's
``mapped_master_position``.

The measures are the study's (``twin.study.measures.network_measures``: the numbers the
delay study tabulates); this module adds what the page draws beside them (the series, the
port energies at the end, the packets' ages and counts, the stiffness lines).
"""

from __future__ import annotations

import math

import numpy as np

from twin.study.measures import (
    CONTACT_FORCE_N,
    LOADING_TOP,
    PASSIVE_TOL_J,
    mapped_master_position,
    network_measures,
)

from .metrics import _f, _series

#: J: the passivity observer's tolerance, passive while ``E(t) >= -ENERGY_TOL_J``: the
#: study's (twin.study.measures, whose docstring gives the estimate).
ENERGY_TOL_J = PASSIVE_TOL_J
#: The LoopConfig default of ``position_scale`` (twin/teleop/loop.py), for a scenario that
#: does not set it (contact, force-feedback); the report does not import the loop (MuJoCo),
#: tests/test_report_network.py checks the two agree.
POSITION_SCALE_DEFAULT = 1.0
#: The channel parameters that make a run a network run when above 0 (see the docstring).
CHANNEL_KEYS = ("delay_ms", "jitter_ms", "loss")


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


def contact_windows(t: np.ndarray, f_sensed: np.ndarray, params: dict):
    """Masks (slave, master) of the contact: from the first to the last sample with the
    sensed force above CONTACT_FORCE_N, and the same span one way (half the round trip
    plus the mean jitter) later at the master, where that force arrives.  Outside it the
    master feels no contact (a wave run's drag, a free motion's noise)."""
    on = np.flatnonzero(f_sensed > CONTACT_FORCE_N)
    ws, wm = np.zeros(len(t), bool), np.zeros(len(t), bool)
    if not len(on):
        return ws, wm
    ws[on[0]:on[-1] + 1] = True
    shift = (0.5 * _num(params.get("delay_ms", 0.0)) + _num(params.get("jitter_ms", 0.0))) * 1e-3
    a, b = np.searchsorted(t, [t[on[0]] + shift, t[on[-1]] + shift])
    wm[a:b + 1] = True
    return ws, wm


def loading(pen: np.ndarray, force: np.ndarray, window: np.ndarray) -> np.ndarray:
    """Mask of the loading samples in ``window`` (:func:`contact_windows`): before the
    force's peak there, the force between CONTACT_FORCE_N and LOADING_TOP times the peak
    (the study's rule, twin.study.measures)."""
    ok = np.isfinite(pen) & np.isfinite(force) & window
    m = np.zeros(len(force), bool)
    if not ok.any():
        return m
    k = int(np.argmax(np.where(ok, force, -np.inf)))
    m[:k + 1] = ok[:k + 1] & (force[:k + 1] >= CONTACT_FORCE_N) & \
        (force[:k + 1] <= LOADING_TOP * force[k])
    return m


def stiffness_line(pen: np.ndarray, force: np.ndarray, window: np.ndarray,
                   k: float | None) -> dict | None:
    """The line ``force = k pen + c`` drawn for a measured stiffness ``k`` (N/m), through the
    mean of the loading samples: ``{"k_N_m", "c_N", "samples", "pen_range_m"}``, None
    without ``k`` or loading samples."""
    m = loading(pen, force, window)
    if k is None or not m.any():
        return None
    return {"k_N_m": k, "c_N": _f(np.mean(force[m] - k * pen[m])), "samples": int(m.sum()),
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
        out["p_master"] = mapped_master_position(mp["pose.position"], scale)
        out["p_slave"] = sp["pose.position"]
    if "table_height" in params and "p_master" in out:  # contact: penetrations, forces on +z
        h = _num(params["table_height"])
        out["table_height_m"] = h
        out["pen_master"] = h - out["p_master"][:, 2]
        out["pen_slave"] = h - out["p_slave"][:, 2]
        out["f_displayed_z"] = -out["f_master"][:, 2]
        out["f_sensed_z"] = -out["f_slave"][:, 2]
        out["contact_slave"], out["contact_master"] = contact_windows(
            out["t"], out["f_sensed_z"], params)
    return out


def measures(run, params: dict, scenario: str | None) -> dict:
    """The network measures of ``run``: the study's, on the log's rows."""
    return network_measures(run.rows(), run.layout, params, scenario)


def report_extras(a: dict, m: dict) -> dict:
    """What the page shows beyond the measures ``m``: the observer's parts at the end of
    the run, the packets' ages and counts, the stiffness lines drawn."""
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
        out["fit_perceived"] = stiffness_line(a["pen_master"], a["f_displayed_z"],
                                              a["contact_master"],
                                              m.get("stiffness_perceived_N_m"))
        out["fit_environment"] = stiffness_line(a["pen_slave"], a["f_sensed_z"],
                                                a["contact_slave"],
                                                m.get("stiffness_environment_N_m"))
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
    m = measures(run, params, scenario)
    return {**m, **report_extras(a, m)}, a
