"""Scenario parameters: one small TOML file per scenario, validated key by key.

Each file under ``twin/scenarios/`` lists the scenario's parameters with their defaults; the
scenario's ``SCHEMA`` gives each key a type and a range.  ``--set key=value`` overrides a
key.  An unknown key, a wrong type or an out-of-range value is a ``ParamError`` naming the
key (the CLI turns it into exit code 2).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: The value of a parameter: the schema's ``type`` (bool, int, float or str).
ParamValue = bool | int | float | str


class ParamError(ValueError):
    """A scenario parameter that is unknown, of the wrong type or out of range."""


@dataclass(frozen=True)
class Param:
    type: type
    lo: float | None = None
    hi: float | None = None
    choices: tuple[ParamValue, ...] | None = None
    doc: str = ""
    #: A key with a default may be left out of the scenario's file (the network's keys).
    default: ParamValue | None = None
    #: A key that may be absent altogether (a per-direction override of a shared key).
    optional: bool = False

    def check(self, key: str, value: ParamValue) -> ParamValue:
        if self.type is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if (self.type is not bool and isinstance(value, bool)) or not isinstance(value, self.type):
            raise ParamError(f"{key}: expected {self.type.__name__}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ParamError(f"{key}: must be a finite number, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ParamError(f"{key}: {value!r} is not valid; choose one of {list(self.choices)}")
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            raise ParamError(f"{key}: {value!r} is outside [{self.lo}, {self.hi}]")
        return value

    def parse(self, key: str, text: str) -> ParamValue:
        """Convert a ``--set`` string to this parameter's type."""
        try:
            if self.type is bool:
                low = text.strip().lower()
                if low not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                    raise ValueError(text)
                return low in ("true", "1", "yes", "on")
            return self.type(text)
        except ValueError:
            raise ParamError(f"{key}: expected {self.type.__name__}, got {text!r}") from None


#: ``PKG.MOD:NAME``: a module path and a (dotted) name in it, identifiers only.
_SPEC = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


def check_controllers(table: object, where: str) -> dict[str, str]:
    """A scenario file's ``[controllers]`` table: ``master`` and/or ``slave``, each a spec
    ``"PKG.MOD:NAME"`` (docs/teleop.md, "Your controller"); syntax only, the module is
    imported when the run starts."""
    if not isinstance(table, dict):
        raise ParamError(f"{where}: controllers: expected a table, got {table!r}")
    out = {}
    for side, spec in table.items():
        if side not in ("master", "slave"):
            raise ParamError(f"{where}: controllers.{side}: unknown side; choose master or "
                             "slave")
        if not isinstance(spec, str) or not _SPEC.fullmatch(spec.strip()):
            raise ParamError(f"{where}: controllers.{side}: expected \"PKG.MOD:NAME\", got "
                             f"{spec!r}")
        out[side] = spec.strip()
    return out


def load(name: str, schema: dict[str, Param],
         overrides: list[str] | None = None) -> dict[str, ParamValue]:
    """Parameters of scenario ``name``: its TOML file, then ``key=value`` overrides."""
    path = HERE / f"{name.replace('-', '_')}.toml"
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ParamError(f"{path}: no parameter file for scenario {name!r}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{path}: {exc}") from None
    params: dict = {}
    if "faults" in raw:  # scripted faults (twin.scenarios.faults), not a parameter
        from .faults import check_count, faults_from_table

        params["faults"] = check_count(faults_from_table(raw.pop("faults"), path.name))
    if "controllers" in raw:  # a controller of the user's own per side, not a parameter
        params["controllers"] = check_controllers(raw.pop("controllers"), path.name)
    for key, value in raw.items():
        if key not in schema:
            raise ParamError(f"{path.name}: unknown key {key!r}; valid keys: {sorted(schema)}")
        params[key] = schema[key].check(key, value)
    for key, p in schema.items():
        if key not in params and p.default is not None:
            params[key] = p.default
    missing = sorted(k for k in set(schema) - set(params) if not schema[k].optional)
    if missing:
        raise ParamError(f"{path.name}: missing keys {missing}")
    for item in overrides or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep:
            raise ParamError(f"--set: expected key=value, got {item!r}")
        if key not in schema:
            raise ParamError(f"{key}: unknown key; valid keys: {sorted(schema)}")
        params[key] = schema[key].check(key, schema[key].parse(key, text))
    return params
