"""Command line: ``twin check`` (later issues add run, report, render, design)."""

from __future__ import annotations

import argparse
import sys


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="twin", description="Haptic teleoperation digital twin")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    c = sub.add_parser("check", help="one-screen summary of the kinematic self-checks")
    c.add_argument("--seed", type=int, default=0, help="seed of the sampled poses (default 0)")
    c.add_argument("--json", metavar="FILE", help="also write the checks as JSON to FILE")
    c.add_argument("--no-models", action="store_true",
                   help="only the analytic self-checks (skip the MuJoCo cross-checks)")
    from .design.cli import add_parser as add_design
    from .render.cli import add_parser as add_render
    from .report.cli import add_parser as add_report

    add_design(sub)
    add_report(sub)
    add_render(sub)
    r = sub.add_parser("run", help="run a scenario headless and log it to MCAP")
    r.add_argument("scenario", nargs="?", help="scenario name (see --list)")
    r.add_argument("--list", action="store_true", help="list the scenarios and exit")
    r.add_argument("--duration", type=float, help="simulated seconds (overrides the file)")
    r.add_argument("--seed", type=int, help="random seed (overrides the file)")
    r.add_argument("--out", default="renders/runs", help="output directory (default %(default)s)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario parameter (repeatable)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _run(args, parser) -> int:
    from . import scenarios

    if args.list:
        for name, sc in scenarios.SCENARIOS.items():
            print(f"{name:<16s} {sc.doc}")
        return 0
    if args.scenario is None:
        parser.error("run: a scenario name is required (or --list)")
    try:
        params = scenarios.parameters(args.scenario, args.set, args.duration, args.seed)
    except scenarios.ParamError as exc:
        print(f"twin run: {exc}", file=sys.stderr)
        return 2
    from ._outputs import writable_dir

    reason = writable_dir(args.out)
    if reason is not None:
        print(f"twin run: --out: cannot write into {args.out!r} ({reason})", file=sys.stderr)
        return 2
    from ._jit import cache_is_warm

    if not cache_is_warm():
        print("twin run: compiling the simulation kernels (the first run after an install "
              "or a source change; about two minutes, cached for the next runs)",
              file=sys.stderr, flush=True)
    from .teleop.run import run_scenario

    summary = run_scenario(args.scenario, params, args.out,
                           progress=False if args.quiet else None)
    print(f"{args.scenario}: {summary['simulated_time_s']:.2f} s simulated in "
          f"{summary['wall_time_s']:.1f} s ({summary['real_time_factor']:.2f}x real time); "
          f"max loop-closure violation {summary['closure_violation_max_m']:.2e} m; "
          f"watchdog trips {summary['watchdog_trips']}; log {summary['log']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command == "check":
        from .check import main as check_main

        if args.json is not None:
            from pathlib import Path

            parent = Path(args.json).resolve().parent
            if not parent.is_dir():
                parser.error(f"--json: directory {parent} does not exist")
        return check_main(seed=args.seed, json_path=args.json, models=not args.no_models)
    if args.command == "run":
        return _run(args, parser)
    if args.command == "design":
        from .design.cli import run as design_run

        return design_run(args)
    if args.command == "report":
        from .report.cli import run as report_run

        return report_run(args)
    if args.command == "render":
        from .render.cli import run as render_run

        return render_run(args)
    parser.error(f"unknown command {args.command!r}")  # argparse exits with code 2
    return 2


if __name__ == "__main__":
    sys.exit(main())
