"""The robots' geometry as ``foxglove.SceneUpdate`` entities, from the compiled MuJoCo model.

One entity per body with visible geoms (geom groups that MuJoCo's viewer shows by default,
``mjvOption.geomgroup``: 0-2; the slave's collision geoms, group 3, are left out), its
``frame_id`` the body's frame (the body's MuJoCo name, ``world`` for the world body), which
``twin.live.frames`` publishes on ``/tf``, ``frame_locked`` so the geometry moves with its
frame.  One primitive per geom, at the geom's pose in its body (``geom_pos``,
``geom_quat``), coloured by its rgba (its material's when it has one and its own is
MuJoCo's default):

| MuJoCo geom | Foxglove primitive (sizes are full extents, m) |
|---|---|
| box (half sizes a, b, c) | cube 2a x 2b x 2c |
| sphere (r) | sphere 2r |
| ellipsoid (a, b, c) | sphere 2a x 2b x 2c |
| cylinder (r, half length h), axis z | cylinder 2r x 2r x 2h |
| capsule (r, h) | cylinder 2r x 2r x 2h and spheres 2r at z = +-h |
| plane (half sizes a, b; 0: infinite) | cube 2a x 2b x 1 mm, top at z = 0 (infinite: 20 m) |
| mesh, hfield, sdf | cube of the bounding box (``geom_aabb``): a fallback (none here) |

Sizes, poses and colours are the model's (SI); only the plane's 1 mm thickness and 20 m
stand-in for infinity are display choices.
"""

from __future__ import annotations

import numpy as np

__all__ = ["VISIBLE_GROUPS", "PLANE_THICKNESS", "PLANE_INFINITE", "body_frame", "scene_update",
           "visible_geoms"]

#: Geom groups drawn: MuJoCo's viewer default (mjvOption.geomgroup = 1 1 1 0 0 0).
VISIBLE_GROUPS = (0, 1, 2)
#: Thickness of a plane's slab (m), a display choice (a plane has none).
PLANE_THICKNESS = 0.001
#: Extent drawn for an infinite side of a plane (m), a display choice.
PLANE_INFINITE = 20.0
#: MuJoCo's default geom rgba (a geom with a material and this rgba takes the material's).
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)


def body_frame(model, body: int) -> str:
    """The frame id of a body: its MuJoCo name (``world`` for body 0, ``body<i>`` if
    unnamed)."""
    import mujoco

    if body == 0:
        return "world"
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"


def visible_geoms(model) -> list[int]:
    """Ids of the geoms drawn: those in :data:`VISIBLE_GROUPS` with a non-zero alpha."""
    return [g for g in range(model.ngeom)
            if int(model.geom_group[g]) in VISIBLE_GROUPS and _rgba(model, g)[3] > 0]


def _rgba(model, g: int) -> tuple[float, float, float, float]:
    rgba = tuple(float(v) for v in model.geom_rgba[g])
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = tuple(float(v) for v in model.mat_rgba[mat])
    return rgba


def _pose(fm, pos, quat_wxyz):
    return fm.Pose(position=fm.Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                   orientation=fm.Quaternion(x=float(quat_wxyz[1]), y=float(quat_wxyz[2]),
                                             z=float(quat_wxyz[3]), w=float(quat_wxyz[0])))


def _offset(pos, quat_wxyz, local) -> np.ndarray:
    """``pos`` + R(quat) @ ``local``: a point of the geom's frame in the body's."""
    import mujoco

    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(local, float), np.asarray(quat_wxyz, float))
    return np.asarray(pos, float) + out


def _primitives(model, g: int) -> dict[str, list]:
    """``{"cubes"|"spheres"|"cylinders": [primitive]}`` of geom ``g`` in its body's frame."""
    import foxglove.messages as fm
    import mujoco

    T = mujoco.mjtGeom
    typ = int(model.geom_type[g])
    size = np.asarray(model.geom_size[g], float)
    pos, quat = model.geom_pos[g], model.geom_quat[g]
    r, gg, b, a = _rgba(model, g)
    color = fm.Color(r=r, g=gg, b=b, a=a)

    def v3(x, y, z):
        return fm.Vector3(x=float(x), y=float(y), z=float(z))

    if typ == T.mjGEOM_BOX:
        return {"cubes": [fm.CubePrimitive(pose=_pose(fm, pos, quat), size=v3(*(2 * size)),
                                           color=color)]}
    if typ == T.mjGEOM_SPHERE:
        d = 2 * size[0]
        return {"spheres": [fm.SpherePrimitive(pose=_pose(fm, pos, quat), size=v3(d, d, d),
                                               color=color)]}
    if typ == T.mjGEOM_ELLIPSOID:
        return {"spheres": [fm.SpherePrimitive(pose=_pose(fm, pos, quat), size=v3(*(2 * size)),
                                               color=color)]}
    if typ in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
        d, h = 2 * size[0], size[1]
        out = {"cylinders": [fm.CylinderPrimitive(pose=_pose(fm, pos, quat), size=v3(d, d, 2 * h),
                                                  bottom_scale=1.0, top_scale=1.0,
                                                  color=color)]}
        if typ == T.mjGEOM_CAPSULE:
            out["spheres"] = [fm.SpherePrimitive(pose=_pose(fm, _offset(pos, quat, (0, 0, s * h)),
                                                            quat), size=v3(d, d, d), color=color)
                              for s in (-1.0, 1.0)]
        return out
    if typ == T.mjGEOM_PLANE:
        sx, sy = (2 * s if s > 0 else PLANE_INFINITE for s in size[:2])
        centre = _offset(pos, quat, (0, 0, -PLANE_THICKNESS / 2))  # top face at the plane
        return {"cubes": [fm.CubePrimitive(pose=_pose(fm, centre, quat),
                                           size=v3(sx, sy, PLANE_THICKNESS), color=color)]}
    # mesh, hfield, sdf: the geom's bounding box (centre, half sizes in the geom frame)
    aabb = np.asarray(model.geom_aabb[g], float)
    return {"cubes": [fm.CubePrimitive(pose=_pose(fm, _offset(pos, quat, aabb[:3]), quat),
                                       size=v3(*(2 * aabb[3:])), color=color)]}


def scene_update(model) -> bytes:
    """The serialized ``foxglove.SceneUpdate`` of the model's visible geometry: one entity
    per body with visible geoms (id ``geoms:<frame>``, frame-locked to the body's frame,
    lifetime 0 = until replaced, timestamp 0), the geom names in its metadata."""
    import foxglove.messages as fm
    import mujoco

    by_body: dict[int, list[int]] = {}
    for g in visible_geoms(model):
        by_body.setdefault(int(model.geom_bodyid[g]), []).append(g)
    entities = []
    for body, geoms in sorted(by_body.items()):
        prims: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": []}
        names = []
        for g in geoms:
            for kind, ps in _primitives(model, g).items():
                prims[kind].extend(ps)
            names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}")
        frame = body_frame(model, body)
        entities.append(fm.SceneEntity(
            timestamp=fm.Timestamp(sec=0, nsec=0), frame_id=frame, id=f"geoms:{frame}",
            frame_locked=True, lifetime=fm.Duration(sec=0, nsec=0),
            metadata=[fm.KeyValuePair(key="geoms", value=",".join(names))], **prims))
    return fm.SceneUpdate(entities=entities).encode()
