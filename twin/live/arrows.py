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

__all__ = ["ForceArrows", "SCALE", "MIN_FORCE"]

#: Arrow length per newton (m/N), a display choice: the scenarios' pushes and contacts
#: (a few N to about 20 N) draw 2-20 cm arrows beside robots of about 1 m.
SCALE = 0.01
#: Forces below this (N) draw no arrow (the F/T noise is 0.05 N rms: docs/teleop.md).
MIN_FORCE = 0.1
_L = TELEOP_LAYOUT
_ARROWS = (  # entity id, frame, force column, origin column (None: the frame's origin), rgba
    ("force:master", _L.topic("/master/wrench_cmd").frame, _L.column("/master/wrench_cmd", "force"),
     _L.column("/master/stylus", "pose.position"), (1.0, 0.55, 0.0, 1.0)),
    ("force:slave", _L.topic("/slave/wrench").frame, _L.column("/slave/wrench", "force"), None,
     (0.9, 0.1, 0.1, 1.0)),
)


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
            t = float(row[0])
            sec = int(math.floor(t))
            ts = fm.Timestamp(sec=sec, nsec=int(round((t - sec) * 1e9)) % 1_000_000_000)
            entities = []
            for eid, frame, cf, co, rgba in _ARROWS:
                f = np.asarray(row[cf:cf + 3], float)
                o = np.asarray(row[co:co + 3], float) if co is not None else np.zeros(3)
                mag = float(np.linalg.norm(f))
                color = fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
                arrows = []
                if math.isfinite(mag) and mag >= MIN_FORCE and np.isfinite(o).all():
                    qx, qy, qz, qw = _quat_x_to(f / mag)
                    length = SCALE * mag
                    head = min(0.3 * length, 0.02)
                    arrows.append(fm.ArrowPrimitive(
                        pose=fm.Pose(position=fm.Vector3(x=o[0], y=o[1], z=o[2]),
                                     orientation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw)),
                        shaft_length=length - head, shaft_diameter=0.004, head_length=head,
                        head_diameter=0.012, color=color))
                label = f"{mag:.1f} N" if math.isfinite(mag) else "F/T: no reading"
                text = fm.TextPrimitive(
                    pose=fm.Pose(position=fm.Vector3(x=o[0], y=o[1], z=o[2] + 0.03),
                                 orientation=fm.Quaternion(w=1.0)),
                    billboard=True, font_size=14.0, scale_invariant=True, color=color,
                    text=label)
                entities.append(fm.SceneEntity(timestamp=ts, frame_id=frame, id=eid,
                                               arrows=arrows, texts=[text]))
            out.append(fm.SceneUpdate(entities=entities).encode())
        return out
