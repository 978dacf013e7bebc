"""``twin log recover BROKEN.mcap --out FIXED.mcap``: a finished log from a killed run's file.

Wiring (twin/cli.py): ``add_parser(sub)`` on the ``twin`` sub-parsers, and
``return run(args)`` when ``args.command == "log"``.  Also runnable alone:
``python -m twin.log.cli recover BROKEN.mcap --out FIXED.mcap``.  Exit codes: 0 done, 2 a bad
argument or a missing file, 1 a file that cannot be read or written (one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

COMMANDS = ("recover",)


class UsageError(Exception):
    """Bad command-line input: reported as one line, exit code 2."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``log`` command (and its sub-commands) to ``twin``'s sub-parsers."""
    p = subparsers.add_parser("log", help="run-log tools (recover a killed run's file)",
                              description="Tools for the run logs (.mcap) of `twin run`.")
    _arguments(p)
    return p


def _arguments(p: argparse.ArgumentParser) -> None:
    p.set_defaults(_log_parser=p)
    sub = p.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    r = sub.add_parser(
        "recover", help="rebuild a finished log (summary, footer, run_end 'recovered') from "
                        "a killed, cut or damaged one",
        description="Rebuild a finished MCAP from a killed, cut or damaged run log: every "
                    "intact chunk and record, a run_end record with status 'recovered', the "
                    "summary and the footer (as `mcap recover` does).")
    r.add_argument("broken", metavar="BROKEN.mcap", help="the run log to recover")
    r.add_argument("--out", required=True, metavar="FIXED.mcap", help="the rebuilt log")


def _recover(args) -> None:
    from .reader import LogError
    from .recover import recover

    src, out = Path(args.broken), Path(args.out)
    if not src.exists():
        raise UsageError(f"BROKEN: no such file: {args.broken!r}")
    if not src.is_file():
        raise UsageError(f"BROKEN: {args.broken!r} is not a file")
    if not os.access(src, os.R_OK):
        raise UsageError(f"BROKEN: cannot read {args.broken!r} (permission denied)")
    if not str(args.out) or out.is_dir():
        raise UsageError(f"--out: {args.out!r} is a directory, not a file")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"--out: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"--out: cannot write into {str(parent)!r}")
    if out.exists() and out.resolve() == src.resolve():
        raise UsageError(f"--out: {args.out!r} is BROKEN itself; write the rebuilt log "
                         f"elsewhere")
    try:
        info = recover(src, out)
    except LogError as exc:
        raise _Failure(f"BROKEN: {exc}") from None
    except OSError as exc:
        raise _Failure(f"--out: cannot write {args.out!r} ({exc.strerror or exc})") from None
    if info["notice"]:
        print(f"twin log recover: {args.broken}: {info['notice']}", file=sys.stderr)
    t = info["t_end_text"]
    span = f"t = 0..{t} s" if t is not None else "no rows"
    if info["reason"] == "nothing lost":
        what = "the log was whole (nothing to recover): rebuilt as it was"
    else:
        what = f"was {info['was']}, now 'recovered'"
    print(f"{args.out}: {info['blocks']} tick blocks, {info['rows']} rows ({span}), "
          f"{info['events']} events; {what}")


class _Failure(Exception):
    """A file that cannot be read or written: one line, exit code 1."""


def run(args) -> int:
    """Execute ``twin log ...``; returns the exit code (0 ok, 2 bad input, 1 failure)."""
    cmd = getattr(args, "log_command", None)
    prog = f"twin log {cmd}" if cmd else "twin log"
    if cmd is None:
        parser = getattr(args, "_log_parser", None)
        if parser is not None:
            parser.print_help(sys.stderr)
        return 2
    try:
        {"recover": _recover}[cmd](args)
    except UsageError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except _Failure as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="twin log", description=__doc__.splitlines()[0])
    _arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
