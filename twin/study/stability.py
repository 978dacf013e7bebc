"""The delay margin of the ``direct`` architecture's loop (position forward, force back).

Along the contact's normal (+z0 of the slave, +j of the master), the master side is the
operator's hand and the stylus: a mass ``m`` held by the grip, a spring ``k`` and damper
``c`` to the scripted hand position (twin/sim/operator.py).  The slave, behind the round
trip delay ``T``, presses the table with a force ``K_env`` times the master displacement
(position forward, the slave's position loop in series with the table), and the master
renders ``force_scale`` of it: the loop gain is

    L(s) = G exp(-s T) / (m s^2 + c s + k),   G = force_scale * position_scale * K_env,

(``position_scale`` turns master metres into slave metres).  At ``T = 0`` the loop is
stable (all coefficients of m s^2 + c s + k + G positive).  Where ``|L(j w)| = 1`` (a
crossover ``w_c``) the phase margin is ``pi - arg(k - m w^2 + j c w)``, and the loop
stays stable for every round trip delay below ``T* = min over crossovers of margin / w_c``.
With no crossover (``G`` below ``min_w |k - m w^2 + j c w|``, the small-gain condition;
``G < k`` is not enough when ``c`` is small: the minimum is about ``c sqrt(k/m)`` then) it
is stable for every delay.

Left out (each lowers the margin; the study's runs include them): the slave's position
loop's own lag (a PD of natural frequency 80 rad/s, twin/controllers/slave.py), the
master's velocity filter and the send period's zero-order hold (half a period of delay).

The numbers (``DEFAULTS``) and where they come from:

- ``k`` = 400 N/m, ``c`` = 8 N s/m, hand mass 0.3 kg: twin/sim/operator.py ``Grip``
  defaults (estimates from the hand-arm impedance literature cited there).
- stylus effective mass 0.502 kg along j of {B} at the home pose: ``stylus_mass()``, the
  mass the master model (models/haptic6dof.xml: links, motors' rotor inertia as
  armature, the loop's constraints) opposes to a force at the handle site, F / a of a
  1 N force at rest (mj_forward with and without it); 0.406 kg along i, 0.295 kg along k.
- ``K_env`` = 5e4 N/m: twin/scenarios/contact.toml ("a stiff PD: ~40 N at 0.8 mm"
  commanded below the surface), i.e. force per metre of commanded (master) penetration,
  the slave's position loop and the table in series.  The zero-delay contact run's
  perceived stiffness (twin.study.measures, ``stiffness_perceived_N_m``: displayed force
  against master penetration, slave units) measures the same quantity.
- ``force_scale`` = 0.023: twin/scenarios/contact.toml; ``position_scale`` = 1.
"""

from __future__ import annotations

import math

__all__ = ["direct_delay_margin", "stylus_mass", "DEFAULTS"]

#: Grip (twin/sim/operator.py), the model's stylus mass along j, contact.toml's K_env and
#: force_scale; see the module docstring.
DEFAULTS = {"grip_stiffness_N_m": 400.0, "grip_damping_N_s_m": 8.0, "hand_mass_kg": 0.3,
            "stylus_mass_kg": 0.502, "k_env_N_m": 40.0 / 0.0008, "force_scale": 0.023,
            "position_scale": 1.0}


def direct_delay_margin(k_env_N_m: float = DEFAULTS["k_env_N_m"],
                        force_scale: float = DEFAULTS["force_scale"],
                        position_scale: float = DEFAULTS["position_scale"],
                        mass_kg: float | None = None,
                        damping_N_s_m: float = DEFAULTS["grip_damping_N_s_m"],
                        stiffness_N_m: float = DEFAULTS["grip_stiffness_N_m"]) -> dict:
    """The round trip delay margin of the direct loop (module docstring).

    Args:
        k_env_N_m: force per slave metre of commanded penetration (N/m).
        force_scale: N rendered at the master per N sensed.
        position_scale: slave m per master m.
        mass_kg: the master side's mass (kg); None: hand + stylus of ``DEFAULTS``.
        damping_N_s_m, stiffness_N_m: the grip's damper and spring.

    Returns:
        ``gain_N_m`` (G), ``mass_kg``, ``damping_N_s_m``, ``stiffness_N_m``,
        ``small_gain`` (no crossover: stable for every delay), ``crossover_rad_s`` and
        ``phase_margin_rad`` of the crossover that sets the margin (None if none), and
        ``delay_margin_s`` (round trip; ``math.inf`` when small_gain).
    """
    m = DEFAULTS["hand_mass_kg"] + DEFAULTS["stylus_mass_kg"] if mass_kg is None \
        else float(mass_kg)
    c, k = float(damping_N_s_m), float(stiffness_N_m)
    G = float(force_scale) * float(position_scale) * float(k_env_N_m)
    for name, v in (("mass_kg", m), ("damping_N_s_m", c), ("gain", G)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {v}")
    if not (math.isfinite(k) and k >= 0):
        raise ValueError(f"stiffness_N_m: must be finite and >= 0, got {k}")
    # |k - m w^2 + j c w|^2 = G^2: a quadratic in x = w^2
    a, b, cc = m * m, c * c - 2 * k * m, k * k - G * G
    disc = b * b - 4 * a * cc
    roots = []
    if disc >= 0:
        for sgn in (1.0, -1.0):
            x = (-b + sgn * math.sqrt(disc)) / (2 * a)
            if x > 0:
                roots.append(math.sqrt(x))
    out = {"gain_N_m": G, "mass_kg": m, "damping_N_s_m": c, "stiffness_N_m": k,
           "small_gain": not roots, "crossover_rad_s": None, "phase_margin_rad": None,
           "delay_margin_s": math.inf}
    for w in roots:
        pm = math.pi - math.atan2(c * w, k - m * w * w)  # in (0, pi): c > 0
        if pm / w < out["delay_margin_s"]:
            out.update(crossover_rad_s=w, phase_margin_rad=pm, delay_margin_s=pm / w)
    return out


def stylus_mass(axis: int = 1) -> float:
    """The master's effective mass (kg) at the handle site along axis ``axis`` of {B}
    (0: i, 1: j, 2: k) at the home keyframe: F / a for a 1 N force there, the motors
    unpowered (their rotors' inertia is the joints' armature)."""
    import mujoco
    import numpy as np

    from twin.sim.models import load_model, model_path

    model = load_model(model_path("haptic6dof"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    site = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("base",
                                                                               "handle")}
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "stylus")
    jac = np.zeros((3, model.nv))

    def accel():
        mujoco.mj_forward(model, data)
        mujoco.mj_jacSite(model, data, jac, None, site["handle"])
        return jac @ data.qacc  # at rest: no velocity-product term

    a0 = accel()
    u = data.site_xmat[site["base"]].reshape(3, 3)[:, axis].copy()
    mujoco.mj_applyFT(model, data, u, np.zeros(3), data.site_xpos[site["handle"]].copy(),
                      body, data.qfrc_applied)
    return float(1.0 / (u @ (accel() - a0)))
