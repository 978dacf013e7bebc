"""Every public signature is annotated (issue 16): each ``__all__`` function and each public
method of each ``__all__`` class defined in the project has every parameter and its return
annotated, the annotations resolve at runtime (``typing.get_type_hints``), and none is a
bare ``object`` or ``typing.Any`` (an array is ``NDArray[np.float64]``, a callable
``Callable[...]``).

The compiled kernels (``njit``) are private implementation and are left unannotated (numba
ignores annotations); they are skipped, whether or not numba's JIT is on."""

from __future__ import annotations

import importlib
import inspect
import typing
from collections.abc import Callable, Iterator

import pytest

PACKAGES = ["twin.kinematics", "twin.hardware", "twin.controllers", "twin.sim",
            "twin.scenarios", "twin.design", "twin.teleop", "twin.log", "twin.env"]

_VARIADIC = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)


def _is_kernel(fn: object) -> bool:
    """A numba kernel: a dispatcher, or (``NUMBA_DISABLE_JIT=1``) a function decorated with
    ``njit``."""
    if hasattr(fn, "py_func"):
        return True
    try:
        source = inspect.getsource(fn)
    except (OSError, TypeError):
        return False
    return any(line.lstrip().startswith("@njit") for line in source.splitlines()
               if not line.lstrip().startswith("def "))


def _in_project(obj: object) -> bool:
    return (getattr(obj, "__module__", None) or "").split(".")[0] == "twin"


def _methods(cls: type) -> Iterator[tuple[str, Callable]]:
    """The public methods (and ``__init__``, property getters) a project class defines or
    inherits from a project class."""
    seen = set()
    for klass in cls.__mro__:
        if not _in_project(klass):
            continue
        for name, attr in vars(klass).items():
            if name in seen or (name.startswith("_") and name != "__init__"):
                continue
            seen.add(name)
            if isinstance(attr, (staticmethod, classmethod)):
                attr = attr.__func__
            elif isinstance(attr, property):
                attr = attr.fget
            if inspect.isfunction(attr) and not _is_kernel(attr):
                yield f"{cls.__name__}.{name}", attr


def _callables(package: str) -> Iterator[tuple[str, Callable]]:
    mod = importlib.import_module(package)
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isclass(obj) and _in_project(obj):
            yield from _methods(obj)
        elif inspect.isfunction(obj) and _in_project(obj) and not _is_kernel(obj):
            yield name, obj


def _problems(fn: Callable) -> list[str]:
    try:
        hints = typing.get_type_hints(fn)
    except Exception as exc:  # noqa: BLE001 -- any failure to resolve is the finding
        return [f"annotations do not resolve: {exc!r}"]
    params = list(inspect.signature(fn).parameters.values())
    out = []
    for i, p in enumerate(params):
        if i == 0 and p.name in ("self", "cls"):
            continue
        if p.name not in hints:
            out.append(f"parameter {p.name!r} is not annotated"
                       + (" (*args/**kwargs must be)" if p.kind in _VARIADIC else ""))
    if "return" not in hints:
        out.append("the return is not annotated")
    for key, hint in hints.items():
        if hint is object or hint is typing.Any:
            out.append(f"{key!r} is annotated {hint!r}")
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_public_signatures_are_annotated(package):
    found = list(_callables(package))
    assert found, f"{package}: nothing to check"
    problems = [f"{name}: {msg}" for name, fn in found for msg in _problems(fn)]
    assert not problems, f"{package}:\n  " + "\n  ".join(problems)
