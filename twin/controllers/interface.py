"""Your controller in the twin: the interface per side, and loading one by name.

A controller of the **master** side sees what the real master's computer reads and returns
what it writes to the drives::

    currents = controller(t, counts, wrench)      # or controller.step(t, counts, wrench)

* ``t``: the tick's time (s, simulated; 1 ms apart);
* ``counts``: (7,) float64, the encoder counts A1..A7 (Table 4.1 signs; 4000 counts/rev,
  A7 1440; NaN when the board could not read the bank);
* ``wrench``: (6,) float64, the slave's F/T reading as it arrives at the master: at the
  tool point, through the map into the master base {B} (N, N m; ``wrench_at_master``,
  the built-in renderer's input before its scaling); zeros while the sensor is not tared
  or its reading is not finite;
* returns (7,) motor currents (A), which the drive model (13-bit D/A, +-5 V, B.1-B.3)
  turns into voltages and the motors into torques ``Kt * I``.

A controller of the **slave** side sees the pose command that arrived and its own sensors,
and returns joint torques::

    torques = controller(t, T_cmd, q, ft)         # or controller.step(t, T_cmd, q, ft)

* ``T_cmd``: (4, 4) the pose of the tool point commanded in the slave base {0} (m; the
  master's pose through the rigid map, docs/teleop.md);
* ``q``: (6,) joint readings J1..J6 (rad, quantised at 400,000 counts/rev);
* ``ft``: (6,) the F/T reading in the sensor frame (N, N m; a push F on the tool reads
  +F; NaN for a faulty sample);
* returns (6,) joint torques (N m).

The arrays passed are the controller's own copies.  ``NAME`` of a spec ``PKG.MOD:NAME`` is
a class (instantiated once, with no arguments; its ``step`` method, else ``__call__``, is
called every tick) or a function (numba-compiled or not) with the signature above.  A
class or a plain function runs at Python speed, called from Python between the two compiled
halves of the tick (``twin.teleop.kernel.tick_open`` / ``tick_close``); when every
controller of a run is a numba-compiled function, they run inside the compiled block of
ticks instead (``twin.controllers.compiled``).  What a controller returns is checked
here (shape, finite); the loop's safety layer treats a raise or a bad value as no command
(docs/teleop.md, "Your controller").
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

#: The sides and the length of what each returns (currents A1..A7, torques J1..J6).
OUTPUT_SIZE = {"master": 7, "slave": 6}


class ControllerSpecError(ValueError):
    """A ``--controller`` spec or a scenario's ``[controllers]`` entry that cannot be
    used: bad syntax, no such module or name, not callable.  Exit code 2 (bad input)."""

    exit_code = 2


def _fail(where: str, msg: str) -> ControllerSpecError:
    return ControllerSpecError(f"{where}: {msg}")


def resolve(target: str, where: str = "--controller") -> Any:
    """The object ``PKG.MOD:NAME`` names (``NAME`` may be dotted: ``Class.method``); the
    module is imported from ``sys.path`` or, failing that, the current directory."""
    mod_name, sep, name = target.partition(":")
    if not sep or not mod_name or not name:
        raise _fail(where, f"expected PKG.MOD:NAME, got {target!r}")
    if os.getcwd() not in sys.path:  # found from the current directory, as `python -m` does
        sys.path.append(os.getcwd())
    try:
        obj = importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        raise _fail(where, f"no module {exc.name!r} (importing {mod_name!r} of "
                           f"{target!r})") from None
    except Exception as exc:  # the user's module raised on import
        raise _fail(where, f"importing {mod_name!r} raised {type(exc).__name__}: "
                           f"{exc}") from None
    for part in name.split("."):
        if not hasattr(obj, part):
            raise _fail(where, f"module {mod_name!r} has no {name!r}")
        obj = getattr(obj, part)
    return obj


class UserController:
    """A controller of one side behind the documented interface: ``out = self(*obs)``
    returns the checked (n,) command, or raises :class:`ControllerFault` saying what was
    wrong (the loop turns that into no command, and an event)."""

    def __init__(self, side: str, fn: Callable, name: str) -> None:
        self.side, self.fn, self.name = side, fn, name
        self.size = OUTPUT_SIZE[side]

    def __call__(self, *obs) -> np.ndarray:
        try:
            out = self.fn(*obs)
        except Exception as exc:
            raise ControllerFault(f"raised {type(exc).__name__}: {exc}") from exc
        try:
            out = np.asarray(out, dtype=float)
        except (TypeError, ValueError):
            raise ControllerFault(f"returned {type(out).__name__}, not {self.size} "
                                  "numbers") from None
        if out.shape != (self.size,):
            raise ControllerFault(f"returned shape {out.shape}, expected ({self.size},)")
        if not np.all(np.isfinite(out)):
            raise ControllerFault("returned a non-finite value")
        return out


class ControllerFault(Exception):
    """A user controller's tick that produced no usable command (the text says why)."""


def check(side: str, target: str, where: str = "--controller") -> None:
    """That spec ``target`` names something :func:`make` can use for ``side``, without
    instantiating it (the CLI's check before a run starts)."""
    obj = resolve(target, where)
    if not (inspect.isclass(obj) or callable(obj) or callable(getattr(obj, "step", None))):
        raise _fail(where, f"{side}={target}: {type(obj).__name__} is neither a class, a "
                           "function nor an object with step() or __call__")


def make(side: str, target: Any, where: str = "--controller") -> UserController:
    """The controller of ``side`` that ``target`` names: a spec ``PKG.MOD:NAME``, or the
    class, instance or function itself (from Python)."""
    if side not in OUTPUT_SIZE:
        raise _fail(where, f"side {side!r} is unknown; choose master or slave")
    name = target if isinstance(target, str) else getattr(target, "__name__",
                                                          type(target).__name__)
    obj = resolve(target, where) if isinstance(target, str) else target
    if inspect.isclass(obj):
        try:
            obj = obj()
        except Exception as exc:
            raise _fail(where, f"{side}={name}: instantiating it raised "
                               f"{type(exc).__name__}: {exc}") from None
    fn = getattr(obj, "step", None)
    if not callable(fn):
        fn = obj
    if not callable(fn):
        raise _fail(where, f"{side}={name}: {type(obj).__name__} is neither a class, a "
                           "function nor an object with step() or __call__")
    return UserController(side, fn, name)


def parse_spec(text: str) -> tuple[str, str]:
    """``SIDE=PKG.MOD:NAME`` of ``--controller`` -> (side, target); syntax only."""
    side, sep, target = text.partition("=")
    side = side.strip()
    if not sep or side not in OUTPUT_SIZE:
        raise _fail("--controller", f"expected master=PKG.MOD:NAME or slave=PKG.MOD:NAME, "
                                    f"got {text!r}")
    target = target.strip()
    mod, colon, name = target.partition(":")
    if not colon or not mod or not name or not all(
            p.isidentifier() for p in mod.split(".") + name.split(".")):
        raise _fail("--controller", f"{side}: expected PKG.MOD:NAME, got {target!r}")
    return side, target

