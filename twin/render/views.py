"""The close-up panes' cameras: the scene's close-up directions, steepened until no sky shows.

The scene defines ``master_closeup`` and ``slave_closeup`` (twin/sim/scene.py); seen through
them as they are, the top quarter of a frame is the black background beyond the floor
(the scene has no skybox) and the robot is small.  A pane therefore uses a *free* camera:

* its azimuth and starting elevation are those of the scene camera of the same name (read
  from the compiled model, so they follow the scene);
* its look-at point and distance are fitted (:func:`twin.render.model.fit_free_camera`) to
  the world bounding boxes of that robot's geoms at a sample of logged times, so the robot
  spans :data:`FILL` of the pane in every logged pose (the desk and table are world geoms,
  not fitted);
* the elevation is lowered in :data:`ELEVATION_STEP` steps until the four corner rays of the
  view hit the floor plane inside its extent: then the view's footprint (a convex
  quadrilateral) lies on the floor and no background pixel is left (:func:`sky_free`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Fraction of the pane's width or height the robot spans; the rest leaves room for arrows.
FILL = 0.8
#: deg, elevation search step and the steepest view tried (looking almost straight down).
ELEVATION_STEP = 2.5
STEEPEST = -80.0
#: Logged times sampled for the fit (the robot's reach over the run).
FIT_SAMPLES = 24
#: Scene camera and robot (root body name) of each close-up pane, left to right.
PANES = (("master", "master_closeup", "master/haptic_base"),
         ("slave", "slave_closeup", "slave/crs_base"))


@dataclass
class PaneView:
    """A pane's free camera (MuJoCo's convention: degrees, elevation < 0 looks down)."""

    name: str  # "master" or "slave"
    source: str  # the scene camera whose azimuth it keeps
    lookat: np.ndarray  # (3,) world, m
    distance: float  # m
    azimuth: float  # deg
    elevation: float  # deg
    extent: float  # m, the largest side of the fitted robot's bounding box

    def mjv_camera(self):
        import mujoco

        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth, cam.elevation = self.azimuth, self.elevation
        return cam


def _basis(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors (world) of a free camera."""
    az, el = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return fwd, right, np.cross(right, fwd)


def camera_direction(model, data, camera: str) -> tuple[float, float]:
    """Azimuth and elevation (deg) of the scene camera ``camera``'s line of sight."""
    import mujoco

    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        raise ValueError(f"the scene has no camera {camera!r}")
    fwd = -data.cam_xmat[cid].reshape(3, 3)[:, 2]  # a camera looks along its -z axis
    return (math.degrees(math.atan2(fwd[1], fwd[0])),
            math.degrees(math.asin(np.clip(fwd[2], -1.0, 1.0))))


def robot_geoms(model, root_body: str) -> np.ndarray:
    """Ids of the visible geoms of the bodies under ``root_body`` (groups 0-2, rgba a > 0)."""
    import mujoco

    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root_body)
    if root < 0:
        raise ValueError(f"the scene has no body {root_body!r}")
    body = model.geom_bodyid
    keep = ((model.body_rootid[body] == root) & (model.geom_group <= 2)
            & (model.geom_rgba[:, 3] > 0))
    return np.flatnonzero(keep)


_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def geom_corners(model, data, geoms: np.ndarray) -> np.ndarray:
    """World corners (8 per geom, m) of the geoms' bounding boxes in the current pose."""
    c, h = model.geom_aabb[geoms, :3], model.geom_aabb[geoms, 3:]
    R = data.geom_xmat[geoms].reshape(-1, 3, 3)
    local = c[:, None, :] + _SIGNS[None] * h[:, None, :]  # (n, 8, 3)
    return (data.geom_xpos[geoms][:, None, :] + np.einsum("nij,nkj->nki", R, local)).reshape(-1, 3)


def floor_rect(model) -> tuple[np.ndarray, np.ndarray] | None:
    """Centre (x, y) and half extents of the world's floor plane, or None (infinite/none)."""
    import mujoco

    planes = np.flatnonzero((model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
                            & (model.geom_bodyid == 0))
    if len(planes) == 0:
        return None
    g = int(planes[0])
    half = model.geom_size[g, :2]
    if np.any(half <= 0):  # MuJoCo: size 0 = an infinite plane
        return None
    return model.geom_pos[g, :2].copy(), half.copy()


def sky_free(lookat, distance: float, azimuth: float, elevation: float, fovy_deg: float,
             aspect: float, floor: tuple[np.ndarray, np.ndarray] | None,
             floor_z: float = 0.0) -> bool:
    """True when the four corner rays of the view hit the floor (z = ``floor_z``) inside
    its rectangle ``floor`` (centre, half extents; None: an infinite floor)."""
    fwd, right, up = _basis(azimuth, elevation)
    eye = np.asarray(lookat, float) - distance * fwd
    ty = math.tan(math.radians(fovy_deg) / 2.0)
    for sx in (-1, 1):
        for sy in (-1, 1):
            d = fwd + sx * ty * aspect * right + sy * ty * up
            if d[2] >= 0.0 or eye[2] <= floor_z:
                return False
            hit = eye + (floor_z - eye[2]) / d[2] * d
            if floor is not None and np.any(np.abs(hit[:2] - floor[0]) > floor[1]):
                return False
    return True


def sampled_corners(replay, root_body: str, times) -> np.ndarray:
    """World corners (m) of the robot's geom boxes in the logged poses at ``times``.
    Leaves the replay's data at the last time; call ``replay.apply`` before drawing."""
    geoms = robot_geoms(replay.model, root_body)
    pts = []
    for t in times:
        replay.apply(float(t))
        pts.append(geom_corners(replay.model, replay.data, geoms))
    return np.concatenate(pts)


def extent(points: np.ndarray) -> float:
    """The largest side (m) of the points' axis-aligned bounding box."""
    return float(np.max(points.max(axis=0) - points.min(axis=0)))


def fit_pane(replay, name: str, camera: str, root_body: str, aspect: float,
             times) -> PaneView:
    """The free camera of one close-up pane (see the module docstring)."""
    from .model import fit_free_camera

    model, data = replay.model, replay.data
    fovy = float(model.vis.global_.fovy)
    azimuth, elevation = camera_direction(model, data, camera)
    pts = sampled_corners(replay, root_body, times)
    floor = floor_rect(model)
    el = elevation
    while True:
        lookat, dist = fit_free_camera(pts, azimuth, el, fovy, aspect, fill=FILL)
        if sky_free(lookat, dist, azimuth, el, fovy, aspect, floor) or el <= STEEPEST:
            break
        el = max(el - ELEVATION_STEP, STEEPEST)
    return PaneView(name, camera, np.asarray(lookat, float), float(dist), float(azimuth),
                    float(el), extent(pts))


def fit_times(replay) -> np.ndarray:
    return np.linspace(replay.t_start, replay.t_end, FIT_SAMPLES)


def fit_panes(replay, aspects: tuple[float, float]) -> list[PaneView]:
    """The master's and the slave's pane cameras for panes of width/height ``aspects``."""
    times = fit_times(replay)
    return [fit_pane(replay, name, cam, root, a, times)
            for (name, cam, root), a in zip(PANES, aspects, strict=True)]
