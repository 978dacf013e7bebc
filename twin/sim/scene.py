"""The teleoperation scene: master and slave side by side, a table top as contact surface.

Composed with MjSpec from the two robot files (each keeps only its robot), so the table can
be placed by argument; ``python -m twin.sim.scene`` exports the default composition as
``models/scene.xml`` for MuJoCo's viewer (``python -m mujoco.viewer --mjcf models/scene.xml``).
World frame: z up, the slave's base frame {0} at the origin, the operator on the -y side.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from twin._types import ArrayLike, FloatArray

from .master import MasterSim
from .models import MODELS_DIR, ModelError, model_path
from .slave import SlaveSim

SCENE_PATH = MODELS_DIR / "scene.xml"
MASTER_PREFIX, SLAVE_PREFIX = "master/", "slave/"

#: Where the master's base frame {B} sits in the world (m): on a desk 1.1 m to the left of
#: the slave, its bottom five-bar 120 mm above the desk top (0.8 m).
MASTER_POS = (-1.1, 0.0, 0.92)
DESK_TOP = 0.80


@dataclass(frozen=True)
class TableSpec:
    """The contact surface: a table top in front of the slave (m, slave base frame = world).

    The slave's home (ready) posture holds the tool point at (0.330, 0, 0.385) pointing
    down; the default top is 85 mm below it, within reach of a vertical push.
    """

    height: float = 0.300
    x: float = 0.45
    half_size: tuple[float, float] = (0.25, 0.35)
    thickness: float = 0.03

    def validate(self) -> None:
        if not (0.05 <= self.height <= 0.9):
            raise ValueError(f"table height: {self.height} m is outside 0.05..0.9 m")
        if not (0.1 <= self.x <= 0.8):
            raise ValueError(f"table x: {self.x} m is outside 0.1..0.8 m")
        if min(self.half_size) <= 0 or self.thickness <= 0:
            raise ValueError("table half_size and thickness: must be positive")


def _look_at(pos: ArrayLike, target: ArrayLike) -> FloatArray:
    """Camera quaternion (w, x, y, z): MuJoCo cameras look along -z with y up."""
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    back = pos - target
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    R = np.stack([right, up, back], axis=1)
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return q


def _set_options(spec: mujoco.MjSpec) -> None:
    # The robot files' options (attach keeps the parent's): 1 ms, implicitfast, Newton.
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.iterations = 50
    spec.option.tolerance = 1e-10


def build_scene_spec(table: TableSpec = TableSpec(), hand_mass: float = 0.0) -> mujoco.MjSpec:
    """MjSpec of the scene with the table ``table``; ``hand_mass`` > 0 (kg) puts the
    simulated operator's hand (a jointless sphere) on the master's handle."""
    table.validate()
    if not (np.isfinite(hand_mass) and 0.0 <= hand_mass <= 2.0):
        raise ValueError(f"hand_mass: must be in 0..2 kg, got {hand_mass}")
    spec = mujoco.MjSpec()
    spec.modelname = "teleoperation_scene"
    _set_options(spec)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.stat.center = [-0.35, 0.0, 0.6]
    spec.stat.extent = 1.2
    wb = spec.worldbody
    wb.add_light(name="sun", pos=[0, -1.0, 3.0], dir=[0, 0.3, -1.0],
                 type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7],
                 castshadow=True)
    wb.add_light(name="fill", pos=[-1.0, -2.0, 2.0], dir=[0.3, 1.0, -0.6],
                 diffuse=[0.3, 0.3, 0.3], castshadow=False)
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05],
                rgba=[0.82, 0.82, 0.8, 1])
    h, t = table.height, table.thickness
    wb.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[table.half_size[0], table.half_size[1], t / 2],
                pos=[table.x, 0, h - t / 2], rgba=[0.55, 0.42, 0.3, 1], friction=[0.6, 0.01, 1e-4])
    for sx in (-1, 1):
        for sy in (-1, 1):
            wb.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, (h - t) / 2],
                        pos=[table.x + sx * (table.half_size[0] - 0.03),
                             sy * (table.half_size[1] - 0.03), (h - t) / 2],
                        rgba=[0.4, 0.3, 0.22, 1], contype=0, conaffinity=0)
    wb.add_site(name="table_surface", pos=[table.x, 0, h], size=[0.01, 0.01, 0.01])
    wb.add_geom(name="desk", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.3, 0.35, DESK_TOP / 2],
                pos=[MASTER_POS[0], MASTER_POS[1] + 0.05, DESK_TOP / 2],
                rgba=[0.5, 0.5, 0.55, 1], contype=0, conaffinity=0)
    master_frame = wb.add_frame(pos=list(MASTER_POS))
    spec.attach(mujoco.MjSpec.from_file(str(model_path("haptic6dof"))), prefix=MASTER_PREFIX,
                frame=master_frame)
    slave_frame = wb.add_frame(pos=[0.0, 0.0, 0.0])
    spec.attach(mujoco.MjSpec.from_file(str(model_path("crs_a465"))), prefix=SLAVE_PREFIX,
                frame=slave_frame)
    if hand_mass > 0:
        stylus = spec.body(MASTER_PREFIX + "stylus")
        handle = spec.site(MASTER_PREFIX + "handle")
        hand = stylus.add_body(name="operator_hand", pos=handle.pos)
        hand.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.03, 0, 0], mass=hand_mass,
                      rgba=[0.9, 0.75, 0.65, 0.5], contype=0, conaffinity=0, group=1)
    cams = {
        "overview": ([-0.35, -2.6, 1.5], [-0.35, 0.0, 0.55]),
        "master_closeup": ([-1.1, -0.75, 1.25], [-1.1, 0.0, 0.92]),
        "slave_closeup": ([0.55, -1.1, 0.75], [0.3, 0.0, 0.4]),
    }
    for name, (pos, target) in cams.items():
        wb.add_camera(name=name, pos=pos, quat=_look_at(pos, target), fovy=45)
    return spec


def compile_scene(table: TableSpec = TableSpec(), hand_mass: float = 0.0) -> mujoco.MjModel:
    """The compiled scene with a ``home`` keyframe: both robots at their home poses."""
    spec = build_scene_spec(table, hand_mass)
    _add_home_key(spec)
    return spec.compile()


def _add_home_key(spec: mujoco.MjSpec) -> None:
    """Merge the robots' own ``home`` keys (each sets only its joints) into one ``home``."""
    model = spec.compile()
    qpos = model.qpos0.copy()
    for k in range(model.nkey):
        key_q = model.key_qpos[k]
        mask = np.abs(key_q - model.qpos0) > 0
        qpos[mask] = key_q[mask]
    spec.add_key(name="home", qpos=qpos.tolist())


def scene_xml(table: TableSpec = TableSpec()) -> str:
    spec = build_scene_spec(table)
    _add_home_key(spec)
    spec.compile()
    header = ("<!-- GENERATED by `python -m twin.sim.scene` from haptic6dof.xml and "
              "crs_a465.xml: do not edit by hand. -->\n")
    return header + spec.to_xml()


@dataclass
class Scene:
    """Compiled scene plus the two robots' bindings (names resolved once)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    master: MasterSim
    slave: SlaveSim
    table_geom: int

    @classmethod
    def load(cls, table: TableSpec = TableSpec(), hand_mass: float = 0.0) -> Scene:
        """The scene compiled (its table, the operator's hand of ``hand_mass`` kg on the
        stylus; 0: none), at the ``home`` keyframe, forward-computed.

        Switches MuJoCo's profiler timers off for the whole process
        (:func:`twin.sim._mjc.profiler_timers`: 4 % of a step; the times in every
        ``mjData.timer`` stop advancing, 0 in data made since, unless you switch them back
        on; a timer of your own is left alone)."""
        model = compile_scene(table, hand_mass)
        from ._mjc import profiler_timers

        profiler_timers(False)  # 4 % of a step, read by nothing here (its docstring)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        mujoco.mj_forward(model, data)
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
        if g < 0:
            raise ModelError("scene: has no geom named 'table_top'")
        return cls(model, data, MasterSim(model, data, MASTER_PREFIX),
                   SlaveSim(model, data, SLAVE_PREFIX), g)


def write(path: Path = SCENE_PATH) -> None:
    path.write_text(scene_xml())


if __name__ == "__main__":
    write()
    print(f"wrote {SCENE_PATH}")
