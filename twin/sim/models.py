"""Load MJCF files with errors that name the file and the element.

``load_model`` refuses, each with one line (a ``ModelError``) naming the file and the
element: a missing, empty or truncated file (with MuJoCo's reason), a non-finite number in
any attribute of the XML (MuJoCo would only print a warning), a model that does not compile,
a body with a non-finite or negative mass or, when it has mass, a non-positive inertia, a
non-finite or negative joint parameter, and a model that lacks an element the code looks up
by name (``REQUIRED``: joints, actuators, sites, sensors, the equality constraints that
close the master's loops, the ``home`` keyframe).

The model directory is ``models/`` of the checkout, or ``$TWIN_MODELS_DIR`` when set (a
copy of the models to try a modified one: every ``model_path`` caller, hence ``twin check``,
``twin run`` and the scene, reads it from there).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
MODELS_DIR_ENV = "TWIN_MODELS_DIR"


class ModelError(ValueError):
    """A model file that does not compile, or a named element that it lacks.

    A runtime failure for the command line (exit code 1): the installation's models are
    broken, not the command's arguments."""

    exit_code = 1


def models_dir() -> Path:
    """``$TWIN_MODELS_DIR`` if set, else the checkout's ``models/``."""
    env = os.environ.get(MODELS_DIR_ENV)
    return Path(env) if env else MODELS_DIR


def model_path(name: str) -> Path:
    """Path of ``models/NAME`` (``.xml`` added when missing)."""
    d = models_dir()
    p = d / (name if name.endswith(".xml") else name + ".xml")
    if not p.is_file():
        have = sorted(f.name for f in d.glob("*.xml"))
        raise ModelError(f"{p}: no such model file; available: {have}")
    return p


# -- what the code needs by name ------------------------------------------------------------
def _master_names(prefix: str = "") -> list[tuple[str, str]]:
    from .master import EQUALITIES, PASSIVE_JOINTS
    from .master_model import ACTUATORS, MOTOR_JOINTS

    req = [("joint", j) for j in MOTOR_JOINTS + PASSIVE_JOINTS]
    req += [("actuator", a) for a in ACTUATORS] + [("equality", e) for e in EQUALITIES]
    req += [("site", s) for s in ("base", "stylus", "handle")] + [("body", "stylus")]
    return [(k, prefix + n) for k, n in req]


def _slave_names(prefix: str = "") -> list[tuple[str, str]]:
    from .slave import ACTUATORS, JOINTS

    req = [("joint", j) for j in JOINTS] + [("actuator", a) for a in ACTUATORS]
    req += [("site", s) for s in ("base", "tool", "ft_sensor")]
    req += [("sensor", s) for s in ("ft_force", "ft_torque")]
    return [(k, prefix + n) for k, n in req]


def required_elements(name: str) -> list[tuple[str, str]]:
    """(kind, name) of every element of model file ``name`` (stem) that ``twin.sim`` looks
    up by name; [] for a file the code does not bind by name."""
    if name == "haptic6dof":
        return _master_names() + [("key", "home")]
    if name == "crs_a465":
        return _slave_names() + [("key", "home")]
    if name == "scene":
        from .scene import MASTER_PREFIX, SLAVE_PREFIX

        cams = [("camera", c) for c in ("overview", "master_closeup", "slave_closeup")]
        return (_master_names(MASTER_PREFIX) + _slave_names(SLAVE_PREFIX)
                + [("geom", "table_top"), ("key", "home")] + cams)
    return []


#: Equalities that close the master's kinematic loops (a connect each).
CLOSED_LOOPS = {"haptic6dof": "", "scene": "master/"}


# -- checks before and after the compile ----------------------------------------------------
_STRING_ATTRIBUTES = {"name", "class", "childclass", "file", "model", "prefix", "content_type"}


def _nonfinite_attribute(root: ET.Element) -> str | None:
    """``<tag name=...> attribute="value"`` of the first attribute holding a NaN or an
    infinity, with the nearest named ancestor; None if there is none."""

    def walk(el, where):
        named = el.get("name")
        here = f"<{el.tag} name={named!r}>" if named else f"<{el.tag}> in {where}"
        for attr, value in el.attrib.items():
            if attr in _STRING_ATTRIBUTES:
                continue
            for tok in value.replace(",", " ").split():
                try:
                    v = float(tok)
                except ValueError:
                    continue
                if not math.isfinite(v):
                    return f"{here}: attribute {attr}={value!r} is not finite"
        for child in el:
            found = walk(child, f"<{el.tag} name={named!r}>" if named else where)
            if found:
                return found
        return None

    return walk(root, f"<{root.tag}>")


def _scan_xml(path: Path) -> None:
    """Refuse an empty file and a non-finite value anywhere in the XML (and in the files it
    includes) before MuJoCo compiles it (MuJoCo accepts ``nan`` with a printed warning)."""
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise ModelError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not text.strip():
        raise ModelError(f"{path}: empty file (not an MJCF model)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return  # malformed: MuJoCo's compile says why, naming the line
    bad = _nonfinite_attribute(root)
    if bad:
        raise ModelError(f"{path}: {bad}")
    for inc in root.iter("include"):
        f = inc.get("file")
        if f and (path.parent / f).is_file():
            _scan_xml(path.parent / f)


def _label(model, objtype, kind: str, i: int) -> str:
    name = mujoco.mj_id2name(model, objtype, i)
    return f"{kind} {name!r}" if name else f"{kind} #{i}"


def validate_model(model: mujoco.MjModel, source: str = "model",
                   required=(), closed_loops: str | None = None) -> None:
    """Raise a ``ModelError`` naming the element for a physically meaningless model:
    non-finite values in the compiled arrays below, a negative or non-finite body mass, a
    body with mass whose principal inertias are not all positive, negative joint damping,
    armature or friction loss; or a missing ``required`` (kind, name) element; or, with
    ``closed_loops`` (a name prefix), the master's loop-closing equalities that are not
    active connect constraints."""
    B = mujoco.mjtObj.mjOBJ_BODY
    for i in range(1, model.nbody):
        m, inertia = float(model.body_mass[i]), model.body_inertia[i]
        if not math.isfinite(m) or m < 0:
            raise ModelError(f"{source}: {_label(model, B, 'body', i)} has mass {m!r} "
                             f"(must be finite and >= 0)")
        if m > 0 and not (np.all(np.isfinite(inertia)) and np.all(inertia > 0)):
            raise ModelError(f"{source}: {_label(model, B, 'body', i)} has mass {m:g} kg but "
                             f"inertia {inertia.tolist()} (must be finite and > 0)")
    arrays = (("body", B, ("body_pos", "body_quat", "body_ipos", "body_iquat")),
              ("joint", mujoco.mjtObj.mjOBJ_JOINT, ("jnt_pos", "jnt_axis", "jnt_range")),
              ("geom", mujoco.mjtObj.mjOBJ_GEOM, ("geom_size", "geom_pos", "geom_quat",
                                                   "geom_friction")),
              ("site", mujoco.mjtObj.mjOBJ_SITE, ("site_pos", "site_quat")),
              ("actuator", mujoco.mjtObj.mjOBJ_ACTUATOR, ("actuator_gear",
                                                           "actuator_ctrlrange")),
              ("equality", mujoco.mjtObj.mjOBJ_EQUALITY, ("eq_data", "eq_solref", "eq_solimp")))
    for kind, objtype, names in arrays:
        for attr in names:
            a = getattr(model, attr, None)
            if a is None or a.size == 0:
                continue
            bad = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise ModelError(f"{source}: {_label(model, objtype, kind, i)}: {attr} "
                                 f"{a[i].tolist()} is not finite")
    for attr in ("dof_damping", "dof_armature", "dof_frictionloss"):
        a = getattr(model, attr)
        bad = ~(np.isfinite(a) & (a >= 0))
        if bad.any():
            j = int(model.dof_jntid[int(np.argmax(bad))])
            raise ModelError(f"{source}: {_label(model, mujoco.mjtObj.mjOBJ_JOINT, 'joint', j)}: "
                             f"{attr.removeprefix('dof_')} {float(a[np.argmax(bad)])!r} "
                             f"(must be finite and >= 0)")
    if not (math.isfinite(model.opt.timestep) and model.opt.timestep > 0):
        raise ModelError(f"{source}: <option timestep> {model.opt.timestep!r} (must be > 0)")
    for kind, name in required:
        element_id(model, kind, name, source)
    if closed_loops is not None:
        from .master import EQUALITIES

        for e in EQUALITIES:
            i = element_id(model, "equality", closed_loops + e, source)
            if model.eq_type[i] != mujoco.mjtEq.mjEQ_CONNECT or not model.eq_active0[i]:
                raise ModelError(f"{source}: equality {closed_loops + e!r} must be an active "
                                 f"connect (it closes one of the master's loops)")


def load_model(path: str | Path, validate: bool = True) -> mujoco.MjModel:
    """Compile an MJCF file; a failure names the file and MuJoCo's reason in one line.

    With ``validate`` (default) the XML is scanned for non-finite values first and the
    compiled model is checked by ``validate_model`` (with the ``required_elements`` of a
    project model file)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    if validate:
        _scan_xml(path)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        reason = " ".join(str(exc).split())
        raise ModelError(f"{path}: does not compile: {reason}") from None
    if validate:
        validate_model(model, str(path), required_elements(path.stem),
                       CLOSED_LOOPS.get(path.stem))
    return model


def check_models(names=("haptic6dof", "crs_a465")) -> None:
    """Load and validate the project's model files ``names`` (a few ms each): the check the
    commands run before their work, so a broken model is one line naming it, not a
    traceback minutes later."""
    for name in names:
        load_model(model_path(name))


def element_id(model: mujoco.MjModel, kind: str, name: str, source: str = "model") -> int:
    """Id of the element ``name`` of type ``kind`` ("joint", "site", "body", "actuator",
    "sensor", "equality", "camera", "geom", "key"), or a ModelError naming the element and
    the model."""
    objtype = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
    i = mujoco.mj_name2id(model, objtype, name)
    if i < 0:
        import difflib

        count = {"joint": model.njnt, "site": model.nsite, "body": model.nbody,
                 "actuator": model.nu, "sensor": model.nsensor, "equality": model.neq,
                 "camera": model.ncam, "geom": model.ngeom, "key": model.nkey}.get(kind, 0)
        names = [mujoco.mj_id2name(model, objtype, k) or "" for k in range(count)]
        near = difflib.get_close_matches(name, [n for n in names if n], n=3)
        hint = f"; did you mean {', '.join(repr(n) for n in near)}?" if near else ""
        raise ModelError(f"{source}: has no {kind} named {name!r}{hint}")
    return i
