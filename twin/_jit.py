"""The project's one numba entry point: every compiled kernel is declared with :func:`njit`.

Kernels are plain Python functions over floats and preallocated float64 arrays; numba
compiles them on first call and keeps the machine code in its on-disk cache (``cache=True``,
next to the source in ``__pycache__``), so a second process starts without compiling.
Options, and why:

* ``error_model="numpy"``: a division by zero gives inf/NaN as numpy does (the kinematics
  document NaN as the answer where a pose has no solution), never ``ZeroDivisionError``.
* ``fastmath`` off: the kernels keep IEEE semantics and the operation order of the source,
  so results are reproducible bit for bit (the parity tests compare logs to golden ones).
* ``NUMBA_DISABLE_JIT=1`` (numba's own switch) runs every kernel as the plain Python it is
  written in: slow, but debuggable, and the tests run both ways where that is cheap.

Cache validity: numba invalidates a cached function when *its own* file changes, not when a
kernel it calls (from another file, compiled into it) does, so an edited kinematics kernel
would leave the loop's cached machine code stale.  The cache therefore lives in a directory
named by a hash of every source file that kernels are compiled from or read constants of
(``twin/__pycache__/numba-HASH``; the CLI, design, live, report, render and most of the log are
left out, see ``_compiled_in``): an edit of those starts a fresh cache (the first run after
it compiles again, one to three minutes for the loop).  ``NUMBA_CACHE_DIR``, if set by the
user, wins.  This module must be imported before numba (every kernel module imports it first).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


# Sources that no kernel compiles in (no ``njit`` code, no constant a kernel reads): editing
# them keeps the cache.  Everything else counts, including modules whose constants a kernel
# freezes at compile time (``twin.log.ticks``'s layout, the kinematics' parameters).
_NOT_COMPILED_DIRS = ("design", "env", "live", "render", "report", "study", "sweep")
_NOT_COMPILED_FILES = ("cli.py", "check.py", "_outputs.py")
_COMPILED_IN_PARTLY = {"log": ("_kernels.py", "handoff.py", "ticks.py"),
                       "scenarios": ("scripts.py",)}


def _compiled_in(rel: Path) -> bool:
    parts = rel.parts
    if len(parts) == 1:
        return parts[0] not in _NOT_COMPILED_FILES
    if parts[0] in _NOT_COMPILED_DIRS:
        return False
    keep = _COMPILED_IN_PARTLY.get(parts[0])
    return keep is None or (len(parts) == 2 and parts[1] in keep)


def _source_hash() -> str:
    h = hashlib.sha1()
    for path in sorted(_PACKAGE.rglob("*.py")):
        rel = path.relative_to(_PACKAGE)
        if _compiled_in(rel):
            h.update(str(rel).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = _PACKAGE / "__pycache__"
    if not os.access(_PACKAGE, os.W_OK):  # a read-only install: the user's cache
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "haptic-twin"
    return str(base / f"numba-{_source_hash()}")


def _prune(current: Path) -> None:
    """Drop caches of older sources, a day after their last use (they can never hit again
    unless the sources return to that exact state)."""
    import shutil
    import time

    for old in current.parent.glob("numba-*"):
        if old != current and time.time() - old.stat().st_mtime > 86400:
            shutil.rmtree(old, ignore_errors=True)


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = _cache_dir()
    if not Path(os.environ["NUMBA_CACHE_DIR"]).exists() and Path(
            os.environ["NUMBA_CACHE_DIR"]).parent.exists():
        _prune(Path(os.environ["NUMBA_CACHE_DIR"]))


def _import_numba():
    """``import numba`` with Ctrl-C and SIGTERM held back until it is done: numba builds its
    runtime through LLVM callbacks called by ctypes, which print and drop an exception raised
    in them, so a KeyboardInterrupt landing there would be lost and the run would go on."""
    from twin._signals import signals_masked

    with signals_masked():
        import numba
    return numba


numba = _import_numba()

__all__ = ["njit", "JIT_ENABLED", "cache_is_warm"]

#: False when numba's JIT is switched off (``NUMBA_DISABLE_JIT=1``): kernels run as Python.
JIT_ENABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")


def cache_is_warm() -> bool:
    """Whether the loop's compiled kernels are in the on-disk cache (no compile ahead)."""
    if not JIT_ENABLED:
        return True
    return any(Path(os.environ["NUMBA_CACHE_DIR"]).rglob("kernel.run_blocks-*.nbi"))


def njit(fn=None, **options):
    """``numba.njit`` with the project's options (cache, numpy error model, no fastmath)."""
    options.setdefault("cache", True)
    options.setdefault("error_model", "numpy")
    if fn is None:
        return lambda f: numba.njit(f, **options)
    return numba.njit(fn, **options)
