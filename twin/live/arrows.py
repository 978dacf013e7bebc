"""Force arrows for Foxglove's 3D panel: ``/forces``, a ``foxglove.SceneUpdate`` per
published row, computed from the row alone.

Two entities, replaced at every message: ``force:master``, the wrench the master renders
(``/master/wrench_cmd``'s force, in ``master_base``) drawn from the stylus point
(``/master/stylus``'s position); ``force:slave``, the F/T reading (``/slave/wrench``'s
force, in the sensor frame ``ft_sensor``) drawn from the sensor's origin.  Each is an arrow
along the force, :data:`SCALE` m per N long, and a label with the magnitude in N; a force
below :data:`MIN_FORCE` (or not finite) draws no arrow, only the label.
"""

from __future__ import annotations

import math

import foxglove.messages as fm
import numpy as np

from twin.log.ticks import TELEOP_LAYOUT

__all__ = ["ForceArrows", "MIN_FORCE", "SCALE"]

#: Arrow length per newton (m/N) of each arrow, display choices: the slave's pushes and
#: contacts (a few N to about 20 N) draw 2-20 cm beside robots of about 1 m; the master
#: renders them scaled by ``force_scale`` (0.023 in the scenarios, under 1.5 N: the thesis'
#: §6.3 target), so its arrow is 25x longer per newton (0.5 N: 12.5 cm), as in the renders.
SCALE = {"force:master": 0.25, "force:slave": 0.01}
#: Forces below these (N) draw no arrow, only the label: twice the F/T noise (0.05 N rms,
#: docs/teleop.md) at the slave, and that times the default force scale at the master.
MIN_FORCE = {"force:master": 0.1 * 0.023, "force:slave": 0.1}
_L = TELEOP_LAYOUT
_ARROWS = (  # entity id, frame, force column, origin column (None: the frame's origin), rgba
    ("force:master", _L.topic("/master/wrench_cmd").frame, _L.column("/master/wrench_cmd", "force"),
     _L.column("/master/stylus", "pose.position"), (1.0, 0.55, 0.0, 1.0)),
    ("force:slave", _L.topic("/slave/wrench").frame, _L.column("/slave/wrench", "force"), None,
     (0.9, 0.1, 0.1, 1.0)),
)


def label(mag: float) -> str:
    """An arrow's label: the force in N to three significant digits (the master's are
    hundredths of a newton)."""
    return f"{mag:.3g} N" if math.isfinite(mag) else "F/T: no reading"


def _quat_x_to(v: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the shortest rotation taking +x onto the unit vector ``v``."""
    c = float(v[0])
    if c < -1.0 + 1e-12:  # opposite: half a turn about z
        return 0.0, 0.0, 1.0, 0.0
    w = math.sqrt((1.0 + c) / 2.0)
    # axis x cross v = (0, -v_z, v_y), scaled by sin(theta/2) / sin(theta) = 1 / (2 w)
    return 0.0, float(-v[2]) / (2 * w), float(v[1]) / (2 * w), w


class ForceArrows:
    """A ``/forces`` producer for ``RunLogger(derived=...)`` and the live server."""

    topic = "/forces"
    schema = "foxglove.SceneUpdate"
    description = "force arrows: master rendered force at the stylus, slave F/T reading"

    def messages(self, rows: np.ndarray) -> list[bytes]:
        out = []
        for row in rows:
            # whole nanoseconds first: floor(t) of t = 1.9999999999998905 would stamp 1 s
            sec, nsec = divmod(int(round(float(row[0]) * 1e9)), 1_000_000_000)
            ts = fm.Timestamp(sec=sec, nsec=nsec)
            entities = []
            for eid, frame, cf, co, rgba in _ARROWS:
                f = np.asarray(row[cf:cf + 3], float)
                o = np.asarray(row[co:co + 3], float) if co is not None else np.zeros(3)
                mag = float(np.linalg.norm(f))
                color = fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
                arrows = []
                if math.isfinite(mag) and mag >= MIN_FORCE[eid] and np.isfinite(o).all():
                    qx, qy, qz, qw = _quat_x_to(f / mag)
                    length = SCALE[eid] * mag
                    head = min(0.3 * length, 0.02)
                    arrows.append(fm.ArrowPrimitive(
                        pose=fm.Pose(position=fm.Vector3(x=o[0], y=o[1], z=o[2]),
                                     orientation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw)),
                        shaft_length=length - head, shaft_diameter=0.004, head_length=head,
                        head_diameter=0.012, color=color))
                text = fm.TextPrimitive(
                    pose=fm.Pose(position=fm.Vector3(x=o[0], y=o[1], z=o[2] + 0.03),
                                 orientation=fm.Quaternion(w=1.0)),
                    billboard=True, font_size=14.0, scale_invariant=True, color=color,
                    text=label(mag))
                entities.append(fm.SceneEntity(timestamp=ts, frame_id=frame, id=eid,
                                               arrows=arrows, texts=[text]))
            out.append(fm.SceneUpdate(entities=entities).encode())
        return out
