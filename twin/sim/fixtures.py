"""Test fixtures built on the robot files with MjSpec (kept out of the robot files)."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from .models import model_path


def master_with_locked_stylus(lock_solref: Sequence[float] = (0.002, 1.0)) -> mujoco.MjModel:
    """The master with a jointless probe body at O6 (site ``probe``, axes of {6}) carrying
    force/torque sensors ``probe_force``/``probe_torque``, and a weld ``stylus_lock`` holding
    the probe to the world where it is at ``qpos0`` (home); move it with ``lock_here``.

    The sensors read what the stylus exerts on the probe, i.e. the wrench the device applies
    to whatever holds it, in the probe frame with the torque about O6."""
    spec = mujoco.MjSpec.from_file(str(model_path("haptic6dof")))
    stylus = spec.body("stylus")
    site = spec.site("stylus")
    probe = stylus.add_body(name="probe", pos=site.pos)
    probe.add_site(name="probe", size=[0.004] * 3)
    spec.add_sensor(name="probe_force", type=mujoco.mjtSensor.mjSENS_FORCE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="probe")
    spec.add_sensor(name="probe_torque", type=mujoco.mjtSensor.mjSENS_TORQUE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="probe")
    # Weld the probe to a mocap body with identity relative pose: the lock then holds the
    # probe wherever the mocap body is put, with no dependence on weld data conventions.
    spec.worldbody.add_body(name="lock_target", mocap=True)
    eq = spec.add_equality(name="stylus_lock", type=mujoco.mjtEq.mjEQ_WELD,
                           objtype=mujoco.mjtObj.mjOBJ_BODY, name1="probe",
                           name2="lock_target")
    # anchor (3), anchor2 (3) ... as MuJoCo lays weld data out: set relpose to identity
    eq.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)
    eq.solref = list(lock_solref)
    eq.solimp = [0.9999, 0.9999, 0.001, 0.5, 2.0]
    return spec.compile()


def lock_here(model: mujoco.MjModel, data: mujoco.MjData, body: str = "probe",
              target: str = "lock_target") -> None:
    """Move the lock's mocap target onto ``body`` as it is now (after mj_forward)."""
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, target)
    k = model.body_mocapid[t]
    data.mocap_pos[k] = data.xpos[b]
    data.mocap_quat[k] = data.xquat[b]


def master_with_held_motors() -> mujoco.MjModel:
    """The master with a joint equality ``hold_A1``..``hold_A7`` per motor (inactive until
    ``hold_motors``): the motors held exactly by the constraint solver, so that only the
    three loop closures decide the passive joints."""
    from .master_model import ACTUATORS, MOTOR_JOINTS

    spec = mujoco.MjSpec.from_file(str(model_path("haptic6dof")))
    for a, j in zip(ACTUATORS, MOTOR_JOINTS, strict=True):
        eq = spec.add_equality(name=f"hold_{a}", type=mujoco.mjtEq.mjEQ_JOINT,
                               objtype=mujoco.mjtObj.mjOBJ_JOINT, name1=j)
        eq.solref = [0.002, 1.0]
        eq.solimp = [0.9999, 0.9999, 0.001, 0.5, 2.0]
    return spec.compile()


def hold_motors(model: mujoco.MjModel, data: mujoco.MjData, q: Sequence[float]) -> None:
    """Hold the seven motor joints at ``q``.  A one-joint equality enforces
    qpos - qpos0 = polycoef[0] (MuJoCo measures it from the reference configuration)."""
    from .master_model import ACTUATORS

    for a, qa in zip(ACTUATORS, q, strict=True):
        e = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, f"hold_{a}")
        adr = model.jnt_qposadr[model.eq_obj1id[e]]
        model.eq_data[e, :5] = [qa - model.qpos0[adr], 0.0, 0.0, 0.0, 0.0]
