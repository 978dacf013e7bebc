"""``twin sweep SPEC.toml [--out DIR] [--workers N] [--address ADDR] [--resume]``.

Wiring (twin/cli.py): ``add_parser(sub)`` on the ``twin`` sub-parsers, and
``return run(args)`` when ``args.command == "sweep"``.  Only argparse is imported by
``add_parser``; the spec, Ray and the simulator are imported by ``run``.

Exit codes (docs/errors.md): 0 the sweep ran (some runs may have failed: their rows say
so); 2 bad input (the spec, an argument, an output folder, an address with no cluster);
1 every run failed, or a runtime failure; Ctrl-C 130 after the table of what finished is
written.  Also ``python -m twin.sweep.cli SPEC ...``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

MAX_WORKERS = 1024


class UsageError(ValueError):
    """Bad command-line input: one line naming the argument, exit code 2."""

    exit_code = 2


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` command to ``twin``'s sub-parsers."""
    p = subparsers.add_parser(
        "sweep", help="run a study of many runs (parameters x seeds) on Ray workers",
        description="Run every point of a sweep spec (TOML) with every seed on Ray workers "
                    "(local by default, a cluster with --address); write DIR/results.parquet, "
                    "DIR/results.csv and DIR/summary.html (docs/sweep.md).")
    _arguments(p)
    return p


def _arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC",
                   help="sweep file (TOML), or the name of an example in "
                        "twin/scenarios/sweeps/")
    p.add_argument("--out", metavar="DIR",
                   help="output directory (default renders/sweeps/SPEC-NAME)")
    p.add_argument("--workers", metavar="N",
                   help="worker processes (default: one per core; on a cluster, all its CPUs)")
    p.add_argument("--address", metavar="ADDR",
                   help="a running Ray cluster, HOST:PORT of its head or 'auto' (default: a "
                        "private local instance)")
    p.add_argument("--resume", action="store_true",
                   help="reuse the completed runs already under DIR/runs/ (same parameters, "
                        "seed and code version)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _workers(text) -> int | None:
    if text is None:
        return None
    try:
        n = int(str(text).strip())
    except ValueError:
        raise UsageError(f"--workers: expected a whole number, got {text!r}") from None
    if not 1 <= n <= MAX_WORKERS:
        raise UsageError(f"--workers: {n} is outside [1, {MAX_WORKERS}]")
    return n


def _address(text) -> str | None:
    if text is None:
        return None
    a = str(text).strip()
    if not a:
        raise UsageError("--address: empty address")
    if a.startswith("ray://"):
        try:
            import grpc  # noqa: F401 - Ray Client needs it
        except ImportError:
            raise UsageError(f"--address: {a!r} is a Ray Client address, which needs "
                             "`pip install 'ray[client]'`; give the head's HOST:PORT "
                             "(ray start --head) from a machine of the cluster instead"
                             ) from None
    elif a != "auto":
        host, sep, port = a.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise UsageError(f"--address: expected HOST:PORT or 'auto', got {a!r}")
    return a


def run(args) -> int:
    from twin._outputs import writable_dir

    from . import html
    from .runner import Progress, run_sweep
    from .spec import load_spec

    workers = _workers(args.workers)
    address = _address(args.address)
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out is not None else Path("renders/sweeps") / spec.path.stem
    if args.out is not None and not str(args.out).strip():
        raise UsageError("--out: empty path")
    reason = writable_dir(out)
    if reason is not None:
        raise UsageError(f"--out: cannot write into {str(out)!r} ({reason})")
    if spec.keep_logs:
        _check_disk(spec, out)
    prog = "twin sweep"

    def notice(msg):
        print(f"{prog}: {msg}", file=sys.stderr, flush=True)

    where = f"the Ray cluster at {address}" if address else "local Ray workers"
    if not args.quiet:
        notice(f"{spec.n_runs} runs of {spec.scenario} ({len(spec.points)} points x "
               f"{len(spec.seeds)} seeds) on {where} -> {out}")
    progress = Progress(spec.n_runs, enabled=None if not args.quiet else False)
    try:
        oc = run_sweep(spec, out, workers=workers, address=address, resume=args.resume,
                       progress=progress, notice=notice)
    except KeyboardInterrupt:
        from .runner import _LAST

        oc = _LAST[0]
        if oc is not None and oc.tables is not None:
            html.write(out, spec, oc.rows, oc)
            notice(f"interrupted: {len(oc.rows)} of {oc.total} runs finished, table "
                   f"{oc.tables[0]}")
        raise
    page = html.write(out, spec, oc.rows, oc)
    for m in oc.missing_metrics:
        notice(f"metric {m!r}: no completed run has it (null in the table)")
    ok = len(oc.rows) - oc.failed
    line = (f"{spec.path.stem}: {len(oc.rows)} runs ({oc.ran} run, {oc.reused} reused), "
            f"{ok} completed, {oc.failed} failed, on {oc.workers} worker(s) in "
            f"{oc.wall_s:.1f} s; {oc.tables[0]}, {oc.tables[1].name}, {page.name}")
    print(line)
    best = html.best_point(spec, oc.rows)
    if best is not None:
        pt = ", ".join(f"{k}={v}" for k, v in best["point"].items()) or "(the only point)"
        print(f"  best ({spec.objective['goal']} {spec.objective['metric']}): {pt}: mean "
              f"{best['mean']:.6g} over {best['n']} seeds")
    if oc.failed:
        first = next(r for r in oc.rows if r["status"] != "completed")
        print(f"  {oc.failed} run(s) failed; first: seed {first['seed']}: {first['status']}: "
              f"{first['error']}", file=sys.stderr)
    return 1 if oc.rows and ok == 0 else 0


def _check_disk(spec, out: Path) -> None:
    import shutil

    from twin.cli import LOG_BYTES_PER_S

    need = sum(float(r.params["duration"]) for r in spec.runs("-")) * LOG_BYTES_PER_S
    free = shutil.disk_usage(out).free
    if need > free:
        raise OSError(28, f"about {need / 1e6:.0f} MB needed for the kept logs, "
                          f"{free / 1e6:.0f} MB free", str(out))


def main(argv=None) -> int:
    """``python -m twin.sweep.cli``: the command alone, with twin's error contract."""
    p = argparse.ArgumentParser(prog="twin sweep")
    p.add_argument("--debug", action="store_true")
    _arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except BaseException as exc:
        if isinstance(exc, SystemExit):
            raise
        from twin.cli import classify

        code, msg = classify(exc)
        if args.debug:
            import traceback

            traceback.print_exc()
        print(f"twin sweep: {msg}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
