"""Generate ``models/haptic6dof.xml`` from the analytic geometry of ``HapticMaster``.

The model is written in the assembled home pose (``qpos0`` closed, as MuJoCo's ``connect``
assumes) with every body frame parallel to {B} there, so that each joint's ``ref`` is the
analytic angle of that pose and ``qpos`` equals the analytic angle everywhere.  Run
``python -m twin.sim.master_model`` to rewrite the file; ``tests/test_model_master.py`` fails
if the committed file differs from what this module generates.

Mass properties are estimates from the materials of §4.2.1 (carbon-fibre tube links,
aluminium clamps and frame, the motors, lead counterweights); ``MASSES`` lists each with its
reason and ``models/haptic6dof.md`` tabulates them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from twin.kinematics import HapticMaster

MODEL_PATH = Path(__file__).resolve().parents[2] / "models" / "haptic6dof.xml"

#: Carbon-fibre tube, 12 x 10 mm (estimate of a tube for 170-230 mm links of a desktop
#: device), density 1600 kg/m^3 (typical CFRP): 0.0553 kg/m.
TUBE_KG_PER_M = math.pi / 4 * (0.012**2 - 0.010**2) * 1600.0

#: Component masses (kg), all estimates: name -> (value, reason).
MASSES = {
    "clevis": (0.015, "aluminium clevis at a tube end, about 20 x 20 x 15 mm"),
    "shoulder_hub": (0.040, "aluminium hub clamping a tube to a motor shaft"),
    "shoulder_motor": (0.340, "Maxon RE 35 (graphite brushes): catalogue class ~340 g"),
    "shoulder_clamp": (0.080, "aluminium motor clamp of an RE 35 on the waist frame"),
    "waist_frame": (0.200, "aluminium plate carrying the two shoulder motors"),
    "roll_motor": (0.013, "Maxon RE 10: catalogue class ~13 g"),
    "roll_bracket": (0.010, "aluminium bracket of the RE 10 at the top tip"),
    "wrist_yoke": (0.010, "small aluminium yoke of each passive wrist axis"),
    "stylus": (0.060, "aluminium rod 160 mm x 12 mm (49 g) plus a grip"),
}

#: Rotor inertias (kg m^2), used as joint armature (direct drive: the rotor turns with the
#: joint).  Estimates of the catalogue class: F 2260 ~1.2e-4 (a 60 mm ferrite motor),
#: RE 35 ~7e-6, RE 10 ~7e-9.
ROTOR_INERTIA = {"waist": 1.2e-4, "shoulder": 7.0e-6, "roll": 7.0e-9}

#: Viscous friction of brushes and bearings (N m s/rad), estimates: a few 1e-4 for the
#: large motors, 1e-6 for the RE 10; passive joints are ball-bearing pivots.
DAMPING = {"waist": 3e-4, "shoulder": 1e-4, "roll": 1e-6, "passive": 2e-5}

#: Dry friction of the brushed motors (N m): no-load current x Kt, estimates of the
#: catalogue class (F 2260 ~0.1 A x 250 mN m/A, RE 35 ~0.05 A x 144, RE 10 ~0.02 A x 9);
#: §4.2.2 notes the graphite brushes' higher friction.  MuJoCo joint ``frictionloss``.
FRICTION = {"waist": 0.025, "shoulder": 0.007, "roll": 0.0002}

#: Lead counterweight lever behind the waist axis (m), estimate; its mass is solved so that
#: each waist holds no gravity torque at home ("adjusted to oppose gravity", §4.2.1).
COUNTERWEIGHT_ARM = 0.080

#: Loop-closure constraint softness: MuJoCo clamps solref[0] to >= 2 dt; measured with this
#: model (models/haptic6dof.md), 0.002 s keeps the closure violation below 1e-5 m moving.
CONNECT_SOLREF = "0.002 1"
CONNECT_SOLIMP = "0.9999 0.9999 0.001 0.5 2"

#: Actuators A1..A7 (§6.2 order), their joints and default classes.
ACTUATORS = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")
MOTOR_JOINTS = ("top_waist_joint", "top_shoulder1_joint", "top_shoulder2_joint",
                "bottom_waist_joint", "bottom_shoulder1_joint", "bottom_shoulder2_joint",
                "roll_joint")
MOTOR_CLASSES = ("waist", "shoulder", "shoulder", "waist", "shoulder", "shoulder", "roll")

#: Stall torques of Table 4.2 (N m): the actuators' ctrlrange.
STALL = {"waist": 1.36, "shoulder": 0.394, "roll": 0.00324}


def _num(x) -> str:
    """Shortest text that round-trips the float (geometry must close to 1e-16 m)."""
    x = float(f"{float(x):.15g}")  # drop binary noise such as 0.42000000000000004
    return "0" if abs(x) < 1e-15 else repr(x)


def _f(v) -> str:
    return " ".join(_num(x) for x in np.atleast_1d(v))


def _tube(frm, to, extra_clevis=2):
    """Geoms of a tube link from ``frm`` to ``to`` (body frame) with clevises at its ends."""
    frm, to = np.asarray(frm, float), np.asarray(to, float)
    length = float(np.linalg.norm(to - frm))
    m_tube = TUBE_KG_PER_M * length
    lines = [f'<geom class="tube" fromto="{_f(frm)} {_f(to)}" mass="{m_tube:.6g}"/>']
    for p in (frm, to)[:extra_clevis]:
        lines.append(f'<geom class="clevis" pos="{_f(p)}" mass="{MASSES["clevis"][0]}"/>')
    return lines


class _Pose:
    """Analytic quantities of the home pose that the XML is written in."""

    def __init__(self, dev: HapticMaster) -> None:
        q = dev.home
        fb = dev.fivebar
        self.q = q
        self.top, self.bottom = dev.tips(q)
        self.wrist = dev.wrist_angles(q)
        self.z4 = None
        R3 = fb.distal_frame(q[0:3])
        c4, s4 = math.cos(q[6]), math.sin(q[6])
        self.z3 = R3[:, 2]
        self.z4 = -s4 * R3[:, 0] + c4 * R3[:, 1]
        self.z5 = dev.forward(q)[:3, 2]
        self.fivebars = []
        for k, base in ((0, dev.base_top), (1, dev.base_bottom)):
            qk = q[3 * k: 3 * k + 3]
            o2, o4 = fb.elbows(qk)
            tip = fb.forward(qk)
            alpha3 = math.atan2(*(tip - o2)[[2, 0]])  # in-plane angle at q1 = 90 deg: (x, z)
            alpha4 = math.atan2(*(tip - o4)[[2, 0]])
            self.fivebars.append(dict(base=base, q=qk, o2=o2, o4=o4, tip=tip,
                                      th3=alpha3 - qk[2], th4=alpha4 - qk[1],
                                      n=np.array([0.0, -math.sin(qk[0]), math.cos(qk[0])])))


def _fivebar_xml(name, fb, dev, wrist_xml, cw_mass):
    l1 = dev.fivebar.l1
    n = _f(fb["n"])
    o2, o4, tip = fb["o2"], fb["o4"], fb["tip"]
    sh2, sh1 = np.array([l1, 0, 0]), np.array([-l1, 0, 0])
    a_waist, a_sh1, a_sh2 = (f"{name}_{j}_joint" for j in ("waist", "shoulder1", "shoulder2"))
    w = []
    w.append(f'<body name="{name}_waist" pos="{_f(fb["base"])}">')
    w.append(f'  <joint name="{a_waist}" class="waist" axis="1 0 0" ref="{_num(fb["q"][0])}"/>')
    w.append(f'  <geom class="frame" size="{l1 + 0.02:.4g} 0.01 0.02" '
             f'mass="{MASSES["waist_frame"][0]}"/>')
    for s in (sh1, sh2):
        w.append(f'  <geom class="motor" pos="{_f(s + [0, 0.035 if name == "top" else -0.035, 0])}"'
                 f' mass="{_num(MASSES["shoulder_motor"][0] + MASSES["shoulder_clamp"][0])}"/>')
    w.append(f'  <geom class="lead" pos="0 0 {-COUNTERWEIGHT_ARM}" mass="{cw_mass:.6g}"/>')
    for sname, s, elbow, ename, dist_anchor, th_sh, th_el, jsh in (
        ("shoulder2", sh2, o2, "elbow2", tip - o2, fb["q"][2], fb["th3"], a_sh2),
        ("shoulder1", sh1, o4, "elbow1", tip - o4, fb["q"][1], fb["th4"], a_sh1),
    ):
        w.append(f'  <body name="{name}_{sname}" pos="{_f(s)}">')
        w.append(f'    <joint name="{jsh}" class="shoulder" axis="{n}" ref="{_num(th_sh)}"/>')
        w.append(f'    <geom class="hub" mass="{MASSES["shoulder_hub"][0]}"/>')
        tube = _tube([0, 0, 0], elbow - s)
        for g in (tube[0], tube[2]):  # the hub replaces the clevis at the shoulder
            w.append("    " + g)
        w.append(f'    <body name="{name}_{ename}" pos="{_f(elbow - s)}">')
        w.append(f'      <joint name="{name}_{ename}_joint" class="passive" axis="{n}" '
                 f'ref="{_num(th_el)}"/>')
        for g in _tube([0, 0, 0], dist_anchor):
            w.append("      " + g)
        if ename == "elbow2":
            w.append(f'      <site name="{name}_tip" pos="{_f(dist_anchor)}"/>')
            if wrist_xml:
                w.extend("      " + line for line in wrist_xml(dist_anchor))
        w.append("    </body>")
        w.append("  </body>")
    w.append("</body>")
    return w


def build_master_xml(dev: HapticMaster | None = None,
                     cw_mass: tuple[float, float] = (0.0, 0.0)) -> str:
    """MJCF text of the prototype master (configuration 3) in its home pose."""
    dev = HapticMaster() if dev is None else dev
    if dev.config != 3:
        raise ValueError(f"dev: only the built prototype (config 3) has a model, got {dev.config}")
    P = _Pose(dev)
    l7 = dev.l7
    th4, th5, th6 = P.wrist

    def wrist_xml(tip):
        m = MASSES
        return [
            f'<body name="roll" pos="{_f(tip)}">',
            f'  <joint name="roll_joint" class="roll" axis="{_f(P.z3)}" ref="{_num(th4)}"/>',
            f'  <geom class="yoke" mass="{_num(m["wrist_yoke"][0] + m["roll_bracket"][0])}"/>',
            '  <body name="wrist5">',
            f'    <joint name="wrist5_joint" class="passive" axis="{_f(P.z4)}" '
            f'ref="{_num(th5)}"/>',
            f'    <geom class="yoke" mass="{m["wrist_yoke"][0]}"/>',
            '    <body name="stylus">',
            f'      <joint name="wrist6_joint" class="passive" axis="{_f(P.z5)}" '
            f'ref="{_num(th6)}"/>',
            f'      <geom class="stylus" fromto="0 0 0 0 {_num(-2 * l7)} 0" '
            f'mass="{m["stylus"][0]}"/>',
            f'      <site name="stylus" pos="0 {_num(-l7)} 0"/>',
            f'      <site name="handle" class="handle" pos="0 {_num(-l7)} 0"/>',
            f'      <site name="stylus_bottom" pos="0 {_num(-2 * l7)} 0"/>',
            "    </body>",
            "  </body>",
            "</body>",
        ]

    top = _fivebar_xml("top", P.fivebars[0], dev, wrist_xml, cw_mass[0])
    bot = _fivebar_xml("bottom", P.fivebars[1], dev, None, cw_mass[1])
    tipb = P.fivebars[1]["tip"] - P.fivebars[1]["o2"]
    tipt = P.fivebars[0]["tip"] - P.fivebars[0]["o2"]
    qpos0 = np.concatenate([
        [P.q[0], P.q[2], P.fivebars[0]["th3"]], [th4, th5, th6],
        [P.q[1], P.fivebars[0]["th4"]],
        [P.q[3], P.q[5], P.fivebars[1]["th3"], P.q[4], P.fivebars[1]["th4"]]])
    body = "\n      ".join(top + bot)
    A = [(a, j, c) for a, (j, c) in zip(ACTUATORS, zip(MOTOR_JOINTS, MOTOR_CLASSES,
                                                            strict=True), strict=True)]
    acts = "\n    ".join(f'<motor name="{a}" joint="{j}" class="{c}"/>' for a, j, c in A)
    sens = "\n    ".join(f'<jointpos name="{a}_pos" joint="{j}"/>' for a, j, _ in A)
    return f"""<!-- GENERATED by `python -m twin.sim.master_model` from the analytic HapticMaster:
     do not edit by hand; see models/haptic6dof.md for the derivation and every estimate. -->
<mujoco model="haptic6dof">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" solver="Newton" iterations="50"
          tolerance="1e-10"/>

  <default>
    <default class="haptic">
      <geom contype="0" conaffinity="0" group="2" rgba="0.2 0.2 0.22 1"/>
      <joint damping="{DAMPING["passive"]}" armature="1e-7"/>
      <equality solref="{CONNECT_SOLREF}" solimp="{CONNECT_SOLIMP}"/>
      <default class="waist">
        <joint damping="{DAMPING["waist"]}" armature="{ROTOR_INERTIA["waist"]}"
               frictionloss="{FRICTION["waist"]}"/>
        <motor gear="1" ctrlrange="-{STALL["waist"]} {STALL["waist"]}"/>
      </default>
      <default class="shoulder">
        <joint damping="{DAMPING["shoulder"]}" armature="{ROTOR_INERTIA["shoulder"]}"
               frictionloss="{FRICTION["shoulder"]}"/>
        <motor gear="1" ctrlrange="-{STALL["shoulder"]} {STALL["shoulder"]}"/>
      </default>
      <default class="roll">
        <joint damping="{DAMPING["roll"]}" armature="{ROTOR_INERTIA["roll"]}"
               frictionloss="{FRICTION["roll"]}"/>
        <motor gear="1" ctrlrange="-{STALL["roll"]} {STALL["roll"]}"/>
      </default>
      <default class="passive">
        <joint damping="{DAMPING["passive"]}" armature="1e-7"/>
      </default>
      <default class="tube"><geom type="capsule" size="0.006" rgba="0.1 0.1 0.1 1"/></default>
      <default class="clevis"><geom type="sphere" size="0.01" rgba="0.75 0.75 0.78 1"/></default>
      <default class="hub"><geom type="cylinder" size="0.012 0.012" rgba="0.75 0.75 0.78 1"/>
      </default>
      <default class="motor"><geom type="sphere" size="0.0175" rgba="0.55 0.55 0.6 1"/></default>
      <default class="frame"><geom type="box" rgba="0.7 0.7 0.72 1"/></default>
      <default class="lead"><geom type="sphere" size="0.02" rgba="0.35 0.35 0.38 1"/></default>
      <default class="yoke"><geom type="sphere" size="0.008" rgba="0.75 0.75 0.78 1"/></default>
      <default class="stylus"><geom type="capsule" size="0.006" rgba="0.85 0.45 0.1 1"/>
      </default>
      <default class="handle"><site type="sphere" size="0.012" rgba="0.9 0.6 0.2 0.3"/></default>
    </default>
  </default>

  <worldbody>
    <!-- {{B}}: i = x, j = up, k = towards the operator; Rx(90 deg) puts j on world z. -->
    <body name="haptic_base" childclass="haptic" quat="0.7071067811865476 0.7071067811865476 0 0">
      <site name="base" size="0.005"/>
      <geom class="frame" pos="0 0 -0.04" size="0.06 0.11 0.02" mass="1.0"/>
      {body}
    </body>
  </worldbody>

  <equality>
    <connect name="top_pin" class="haptic" body1="top_elbow2" body2="top_elbow1"
             anchor="{_f(tipt)}"/>
    <connect name="bottom_pin" class="haptic" body1="bottom_elbow2" body2="bottom_elbow1"
             anchor="{_f(tipb)}"/>
    <connect name="stylus_ball" class="haptic" body1="stylus" body2="bottom_elbow2"
             anchor="0 {_num(-2 * l7)} 0"/>
  </equality>

  <actuator>
    {acts}
  </actuator>

  <sensor>
    {sens}
  </sensor>

  <keyframe>
    <key name="home" qpos="{_f(qpos0)}"/>
  </keyframe>
</mujoco>
"""


def counterweights(dev: HapticMaster | None = None) -> tuple[float, float]:
    """Lead masses (kg) that leave each waist with no gravity torque at home.

    The holding torques of the closed-loop mechanism are the minimum-norm motor torques
    tau with S tau + G^T lambda = qfrc_bias (S selects the motor dofs, G the loop-closure
    rows); a lead mass m at COUNTERWEIGHT_ARM behind the waist adds -m g arm to its waist.
    """
    import mujoco

    from .master import loop_holding_torques

    xml = build_master_xml(dev, (0.0, 0.0))
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    tau = loop_holding_torques(model, data)
    g = float(np.linalg.norm(model.opt.gravity))
    # A lead mass behind the waist (at -k) pulls down: waist torque about +i of m g arm.
    per_kg = g * COUNTERWEIGHT_ARM
    return max(0.0, -tau[0] / per_kg), max(0.0, -tau[3] / per_kg)


def write(path: Path = MODEL_PATH) -> str:
    cw = counterweights()
    xml = build_master_xml(cw_mass=tuple(round(c, 4) for c in cw))
    path.write_text(xml)
    return xml


if __name__ == "__main__":
    write()
    print(f"wrote {MODEL_PATH}")
