"""A still picture of a model file at its ``home`` keyframe (the pictures in models/*.md).

    python -m twin.render.model models/scene.xml --out models/images/scene.png
    python -m twin.render.model MODEL.xml --out FILE.png [--width W --height H]
                                [--camera NAME] [--azimuth DEG --elevation DEG] [--no-shadows]

The model is posed at its ``home`` keyframe (``qpos0`` if it has none), ``mj_forward`` runs
(never ``mj_step``), and one frame is drawn offscreen with ``mujoco.Renderer`` set up as
:class:`twin.render.video.FrameRenderer` sets it up for replays (offscreen buffer enlarged to
the frame, shadow flag; FrameRenderer itself is bound to a replay, so those few lines are
repeated here) and written by :func:`twin.render.video.write_png`.  Camera: ``--camera NAME``
(a camera of the model), else a free camera looking at ``--azimuth``/``--elevation``
whose look-at point and distance are fitted to the world bounding boxes of the model's
visible geoms (planes excluded) so the whole model spans 85 % of the frame's width or
height.  A model without lights (the robot-only files ``haptic6dof.xml`` and
``crs_a465.xml`` have none) is lit for the picture: a flat light grey backdrop (a skybox
texture, :data:`BACKDROP`) and two directional lights are added to its MjSpec; nothing else
changes.  A model with lights (``scene.xml``) is drawn as it is.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import MAX_SIZE, RenderError

#: Backdrop colour (RGB, 0..1) of a model without lights; drawn exactly as 0..255 below.
BACKDROP = (0.92, 0.93, 0.95)
BACKDROP_RGB8 = tuple(round(255 * c) for c in BACKDROP)
DEFAULT_SIZE = (800, 600)
DEFAULT_AZIMUTH = 120.0  # deg: MuJoCo's free camera, 90 looks along +y (from the operator)
DEFAULT_ELEVATION = -20.0  # deg: negative looks down
FILL = 0.85  # fraction of the frame's width or height the fitted model spans
#: Geom groups mujoco's default ``mjvOption`` shows (0, 1, 2); 3 = collision, 4 = sites...
VISIBLE_GROUPS = (0, 1, 2)
PROG = "twin.render.model"

__all__ = ["BACKDROP", "ModelPicture", "check_model_inputs", "fit_free_camera", "load_posed",
           "main", "render_model", "render_model_picture"]


@dataclass
class ModelPicture:
    """One rendered picture: ``image`` (H, W, 3) uint8; ``mask`` (H, W) bool, the pixels
    showing a geom of a body other than the world (the robots), or None if not asked for."""

    image: np.ndarray
    mask: np.ndarray | None
    keyframe: str  # "home" or "qpos0"
    camera: str  # a camera name or "free (azimuth A, elevation E)"
    lit: bool  # True: backdrop and lights were added


def check_model_inputs(model_path, out_path=None, width=DEFAULT_SIZE[0],
                       height=DEFAULT_SIZE[1]) -> tuple[Path, Path | None]:
    """Validate the arguments (no rendering); raises :class:`twin.render.RenderError`."""
    src = Path(model_path)
    if src.suffix.lower() != ".xml":
        raise RenderError("MODEL", f"must be an MJCF .xml file, got {str(src)!r}")
    if not src.is_file():
        raise RenderError("MODEL", f"no such file: {str(src)!r}")
    out = None
    if out_path is not None:
        out = Path(out_path)
        if out.suffix.lower() != ".png":
            raise RenderError("--out", f"must end in .png, got {str(out)!r}")
        if not out.parent.is_dir():
            raise RenderError("--out", f"directory {str(out.parent)!r} does not exist")
    for name, v, vmax in (("--width", width, MAX_SIZE[0]), ("--height", height, MAX_SIZE[1])):
        if not (isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= vmax):
            raise RenderError(name, f"must be an integer in 16..{vmax} pixels, got {v!r}")
    return src, out


def load_posed(model_path, lit: bool | None = None):
    """``(model, data, keyframe, lit)``: the compiled model posed at ``home`` (or ``qpos0``),
    after ``mj_forward``.  ``lit=None``: add backdrop and lights only if it has no light."""
    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(str(model_path))
        if lit is None:
            lit = not spec.lights
        if lit:
            _light(spec)
        model = spec.compile()
    except ValueError as exc:  # mujoco's parse and compile errors
        raise RenderError("MODEL", f"cannot load {str(model_path)!r}: "
                                   f"{' '.join(str(exc).split())}") from exc
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return model, data, ("home" if key >= 0 else "qpos0"), lit


def _light(spec) -> None:
    """A flat backdrop and a key and a fill light (both directional, from the camera side)."""
    import mujoco

    spec.add_texture(name="picture_backdrop", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, rgb1=list(BACKDROP),
                     rgb2=list(BACKDROP), width=16, height=16)
    wb = spec.worldbody
    wb.add_light(name="picture_key", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                 dir=[0.3, 0.6, -1.0], diffuse=[0.6, 0.6, 0.6], specular=[0.2, 0.2, 0.2],
                 castshadow=False)
    wb.add_light(name="picture_fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                 dir=[-0.6, 0.4, 0.3], diffuse=[0.25, 0.25, 0.25], specular=[0, 0, 0],
                 castshadow=False)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]


def _visible_corners(model, data) -> np.ndarray:
    """World corners (N, 3) of the bounding boxes of the visible geoms (planes excluded)."""
    import mujoco

    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pts = []
    for g in range(model.ngeom):
        if (model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
                or model.geom_group[g] not in VISIBLE_GROUPS or model.geom_rgba[g, 3] <= 0):
            continue
        c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = data.geom_xmat[g].reshape(3, 3)
        pts.append(data.geom_xpos[g] + (c + signs * h) @ R.T)
    return np.concatenate(pts) if pts else np.empty((0, 3))


def fit_free_camera(points: np.ndarray, azimuth: float, elevation: float, fovy_deg: float,
                    aspect: float, fill: float = FILL) -> tuple[np.ndarray, float]:
    """``(lookat, distance)`` of a free camera at ``azimuth``/``elevation`` (deg, MuJoCo's
    convention) and vertical field of view ``fovy_deg`` such that ``points`` span ``fill``
    of the frame's width or height (whichever binds), centred."""
    az, el = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    ty = math.tan(math.radians(fovy_deg) / 2) * fill
    tx = ty * aspect
    p = np.asarray(points, float)
    lookat = 0.5 * (p.min(axis=0) + p.max(axis=0))
    dist = 1.0
    for _ in range(6):  # perspective: refit the distance, then re-centre the projected box
        rel = p - lookat
        x, y, z = rel @ right, rel @ up, rel @ fwd
        dist = float(max(np.max(np.abs(x) / tx - z), np.max(np.abs(y) / ty - z)))
        depth = z + dist
        u, v = x / depth, y / depth  # tangent-plane image coordinates
        lookat = lookat + dist * (0.5 * (u.min() + u.max()) * right
                                  + 0.5 * (v.min() + v.max()) * up)
    return lookat, dist


def render_model(model_path, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1],
                 camera: str | None = None, azimuth: float = DEFAULT_AZIMUTH,
                 elevation: float = DEFAULT_ELEVATION, shadows: bool = True,
                 mask: bool = False, lit: bool | None = None) -> ModelPicture:
    """Render ``model_path`` at its ``home`` keyframe; see the module docstring.
    ``mask=True`` also renders a segmentation pass (:attr:`ModelPicture.mask`)."""
    import mujoco

    src, _ = check_model_inputs(model_path, None, width, height)
    model, data, keyframe, lit = load_posed(src, lit)
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    if camera is not None:
        cams = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i)
                for i in range(model.ncam)]
        if camera not in cams:
            raise RenderError("--camera", f"unknown camera {camera!r}; valid: "
                                          f"{', '.join(cams) or '(the model has none)'}")
        cam, cam_name = camera, camera
    else:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        pts = _visible_corners(model, data)
        if len(pts):
            lookat, dist = fit_free_camera(pts, azimuth, elevation, float(vis.fovy),
                                           width / height)
        else:  # nothing visible to fit: MuJoCo's own statistics of the model
            lookat, dist = np.asarray(model.stat.center), 2.0 * float(model.stat.extent)
        cam.lookat[:], cam.distance = lookat, dist
        cam.azimuth, cam.elevation = azimuth, elevation
        cam_name = f"free (azimuth {azimuth:g}, elevation {elevation:g})"
    with mujoco.Renderer(model, height=height, width=width) as r:
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        r.update_scene(data, camera=cam)
        image = r.render().copy()
        seg = None
        if mask:
            r.enable_segmentation_rendering()
            r.update_scene(data, camera=cam)
            ids = r.render()
            geom = (ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & (ids[..., 0] >= 0)
            body = np.where(geom, model.geom_bodyid[np.clip(ids[..., 0], 0, None)], 0)
            seg = geom & (body > 0)
    return ModelPicture(image, seg, keyframe, cam_name, lit)


def render_model_picture(model_path, out_path, width: int = DEFAULT_SIZE[0],
                         height: int = DEFAULT_SIZE[1], **kwargs) -> dict:
    """Render ``model_path`` (see :func:`render_model`) and write the PNG ``out_path``.
    Returns ``{"out", "width", "height", "keyframe", "camera", "lit", "bytes"}``."""
    from .video import write_png

    check_model_inputs(model_path, out_path, width, height)
    pic = render_model(model_path, width, height, **kwargs)
    out = Path(out_path)
    write_png(out, pic.image)
    return {"out": str(out), "width": width, "height": height, "keyframe": pic.keyframe,
            "camera": pic.camera, "lit": pic.lit, "bytes": out.stat().st_size}


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL", help="an MJCF model file (.xml)")
    p.add_argument("--out", required=True, metavar="FILE", help="the picture (.png)")
    p.add_argument("--width", default=str(DEFAULT_SIZE[0]), help="pixels (default 800)")
    p.add_argument("--height", default=str(DEFAULT_SIZE[1]), help="pixels (default 600)")
    p.add_argument("--camera", default=None,
                   help="a camera of the model (default: a free camera fitted to the model)")
    p.add_argument("--azimuth", default=str(DEFAULT_AZIMUTH),
                   help=f"free camera azimuth in degrees (default {DEFAULT_AZIMUTH:g})")
    p.add_argument("--elevation", default=str(DEFAULT_ELEVATION),
                   help=f"free camera elevation in degrees (default {DEFAULT_ELEVATION:g})")
    p.add_argument("--no-shadows", action="store_true", help="no shadow mapping")


def _number(name, text, cast):
    try:
        v = cast(text)
    except ValueError:
        kind = "an integer" if cast is int else "a number"
        raise RenderError(name, f"must be {kind}, got {text!r}") from None
    if cast is float and not (math.isfinite(v) and -360.0 <= v <= 360.0):
        raise RenderError(name, f"must be an angle in -360..360 degrees, got {text!r}")
    return v


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=f"python -m {PROG}",
                                description="Render a picture of a MuJoCo model file at its "
                                            "home keyframe (offscreen, PNG).")
    _arguments(p)
    args = p.parse_args(argv)
    try:
        width = _number("--width", args.width, int)
        height = _number("--height", args.height, int)
        azimuth = _number("--azimuth", args.azimuth, float)
        elevation = _number("--elevation", args.elevation, float)
        if not -90.0 < elevation < 90.0:
            raise RenderError("--elevation", f"must be in (-90, 90) degrees, got {elevation:g}")
        info = render_model_picture(args.model, args.out, width, height, camera=args.camera,
                                    azimuth=azimuth, elevation=elevation,
                                    shadows=not args.no_shadows)
    except RenderError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: --out: cannot write {args.out!r} ({exc})", file=sys.stderr)
        return 2
    print(f"{PROG}: {args.model} at {info['keyframe']}, camera {info['camera']}, "
          f"{info['width']}x{info['height']} -> {info['out']} ({info['bytes'] / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
