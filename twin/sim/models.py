"""Load MJCF files with errors that name the file and the element."""

from __future__ import annotations

from pathlib import Path

import mujoco

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"


class ModelError(ValueError):
    """A model file that does not compile, or a named element that it lacks."""


def model_path(name: str) -> Path:
    """Path of ``models/NAME`` (``.xml`` added when missing)."""
    p = MODELS_DIR / (name if name.endswith(".xml") else name + ".xml")
    if not p.is_file():
        have = sorted(f.name for f in MODELS_DIR.glob("*.xml"))
        raise ModelError(f"{p}: no such model file; available: {have}")
    return p


def load_model(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file; a failure names the file and MuJoCo's reason in one line."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        reason = " ".join(str(exc).split())
        raise ModelError(f"{path}: does not compile: {reason}") from None


def element_id(model: mujoco.MjModel, kind: str, name: str, source: str = "model") -> int:
    """Id of the element ``name`` of type ``kind`` ("joint", "site", "body", "actuator",
    "sensor", "equality", "camera"), or a ModelError naming the element and the model."""
    objtype = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
    i = mujoco.mj_name2id(model, objtype, name)
    if i < 0:
        import difflib

        count = {"joint": model.njnt, "site": model.nsite, "body": model.nbody,
                 "actuator": model.nu, "sensor": model.nsensor, "equality": model.neq,
                 "camera": model.ncam}.get(kind, 0)
        names = [mujoco.mj_id2name(model, objtype, k) or "" for k in range(count)]
        near = difflib.get_close_matches(name, [n for n in names if n], n=3)
        hint = f"; did you mean {', '.join(repr(n) for n in near)}?" if near else ""
        raise ModelError(f"{source}: has no {kind} named {name!r}{hint}")
    return i
