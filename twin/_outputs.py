"""Output paths of the command-line tools: checked before the work, written atomically.

``writable_dir`` and ``output_file_problem`` are called where an argument enters, before any
heavy work, so a bad ``--out`` or ``--json`` is one line naming it (exit code 2).
``write_text_atomic`` writes a file through a temporary file in the same directory and
``os.replace``: a reader sees the old file or the whole new one, and a full disk leaves no
0-byte or half-written file behind (the temporary file is removed, the error re-raised).
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path


class OutputError(ValueError):
    """An output path argument that cannot be written: one line naming it, exit code 2."""

    exit_code = 2


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def writable_dir(path: str | Path) -> str | None:
    """Create ``path`` if needed and check that a file can be written in it.

    Returns None when it can, else the reason (for a one-line error naming the argument).
    An empty path is refused (it would silently mean the current directory), and so is an
    existing path that is not a directory (``/dev/null``, a regular file).
    """
    if str(path).strip() == "":
        return "empty path"
    out = Path(path)
    if out.exists() and not out.is_dir():
        return "not a directory"
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".twin-write-test-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return _reason(exc)
    return None


def output_file_problem(path: str | Path) -> str | None:
    """Why the file ``path`` cannot be written (None: it can), checked without creating it:
    an empty path, a directory, a missing parent directory, or a parent in which no file
    can be created (read-only mount, ``/proc``, no permission).  A character device or a
    pipe (``/dev/null``, ``/dev/stdout``) is accepted and written directly."""
    if str(path).strip() == "":
        return "empty path"
    p = Path(path)
    if p.is_dir():
        return "is a directory"
    if p.exists() and not p.is_file():
        return None if os.access(p, os.W_OK) else "permission denied"
    parent = p.parent
    if not parent.is_dir():
        return f"directory {parent} does not exist"
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return _reason(exc)
    if p.exists() and not os.access(p, os.W_OK):
        return "permission denied"
    return None


def check_output_file(path: str | Path, argument: str) -> None:
    """Raise ``OutputError`` ("ARGUMENT: cannot write 'PATH' (REASON)") if ``path`` cannot
    be written."""
    reason = output_file_problem(path)
    if reason is not None:
        raise OutputError(f"{argument}: cannot write {str(path)!r} ({reason})")


def check_output_dir(path: str | Path, argument: str) -> None:
    """Raise ``OutputError`` if no file can be written into the directory ``path``
    (created if needed)."""
    reason = writable_dir(path)
    if reason is not None:
        raise OutputError(f"{argument}: cannot write into {str(path)!r} ({reason})")


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` all or nothing (temporary file, fsync, ``os.replace``).

    On any failure (ENOSPC, EIO, an interruption) the temporary file is removed and the
    exception propagates; ``path`` keeps its previous content (or does not exist).  A
    non-regular existing target (``/dev/null``) is written directly.
    """
    p = Path(path)
    if p.exists() and not p.is_file():
        with open(p, "wb") as fh:
            fh.write(data)
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not exc.filename:
            exc.filename = str(p)  # a failed write of a file object names no file
        raise


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    """``write_bytes_atomic`` of ``text`` encoded."""
    write_bytes_atomic(path, text.encode(encoding))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_broken(path: str | Path) -> bool:
    """Remove ``path`` if it is an empty regular file (what a full disk leaves); True if
    removed."""
    p = Path(path)
    try:
        if p.is_file() and p.stat().st_size == 0:
            p.unlink()
            return True
    except OSError:
        pass
    return False


def is_disk_full(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)
