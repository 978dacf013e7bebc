"""``twin design ...``: optimize, ellipses, workspace, datasheet.

Wiring (twin/cli.py): ``add_parser(sub)`` on the ``twin`` sub-parsers, and
``return run(args)`` when ``args.command == "design"``.  Every sub-command prints a summary,
writes its results to ``--json FILE`` and its PNG figures to ``--out DIR``.  Values are
parsed here, not by argparse, so bad input gives one line naming the argument and exit
code 2 instead of a usage dump or a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

COMMANDS = ("optimize", "ellipses", "workspace", "datasheet")


class UsageError(Exception):
    """Bad command-line input: reported as one line, exit code 2."""

    exit_code = 2


def _budget(argument: str, what: str, memory: float, seconds: float) -> None:
    """Refuse a size argument whose estimated memory (bytes) or time (s) exceeds the limits
    of ``twin.cli.limits`` (one line with the estimate and the limit, exit code 2)."""
    from twin.cli import check_budget

    check_budget(argument, what, memory, seconds, exc=UsageError)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``design`` command (and its sub-commands) to ``twin``'s sub-parsers."""
    p = subparsers.add_parser("design", help="design tools of Chapters 2-3 (GII, culling, "
                                              "ellipses, workspace, datasheet)",
                              description="Design tools of the haptic master (thesis Ch. 2-3).")
    p.set_defaults(_design_parser=p)
    sub = p.add_subparsers(dest="design_command", metavar="SUBCOMMAND")

    def common(sp):
        sp.add_argument("--json", metavar="FILE", help="write the results as JSON")
        sp.add_argument("--out", metavar="DIR", help="write PNG figures into DIR")

    o = sub.add_parser("optimize", help="GII culling optimiser, Table 3.1 rerun")
    o.add_argument("--preset", default="table-3.1",
                   help="parameter grid: table-3.1 (0.5 cm, 299,475 designs), reduced (1 cm) "
                        "or prototype-scale (ranges x 2 at 1 cm)")
    o.add_argument("--workspace", default="path",
                   help="W: path (§2.2.2: y = 10 cm, |x| <= 5 cm) or dexterous (Table 4.2 box)")
    o.add_argument("--resolution", help="grid step in m (default: the preset's)")
    o.add_argument("--workspace-step", default="0.005", help="sampling of W in m (0.005)")
    o.add_argument("--bound", default="2.21",
                   help="bound: 2.21 (default), 2.16, or tight (box bounds then culling, "
                        "docs/design.md section 2; reports (2.21)'s count beside it)")
    o.add_argument("--include-waist", action="store_true",
                   help="3-DOF design matrix (adds the waist's singular value)")
    o.add_argument("--no-verify", action="store_true", help="skip the exhaustive search")
    o.add_argument("--device", default="five-bar",
                   help="five-bar (Table 3.1's study, default) or master (the whole 6-DOF "
                        "master: lengths l1..l7 and reach over the dexterous box, "
                        "docs/design.md section 8; ignores the five-bar options)")
    common(o)

    e = sub.add_parser("ellipses", help="§2.2.2 torque ellipses, GII circles, K vs GII")
    e.add_argument("--reading", default="proximal-first",
                   help="link assignment of the printed (1.5, 10, 7, 5, 6) cm: proximal-first "
                        "(default) or printed")
    e.add_argument("--lengths", help="l1,l2,l3,l4,l5 in m (overrides --reading)")
    e.add_argument("--y", default="0.10", help="path height in m (0.10)")
    e.add_argument("--x-max", default="0.05", help="path half-length in m (0.05)")
    e.add_argument("--points", default="101", help="points on the path (101)")
    common(e)

    w = sub.add_parser("workspace", help="reachable envelope, volume, dexterous box fit")
    w.add_argument("--resolution", default="0.01", help="voxel edge in m (0.01)")
    w.add_argument("--margin", default="0.2", help="least singularity margin in [0, 1) (0.2)")
    w.add_argument("--tilt", default="30", help="tilt (deg) of the orientation set (30)")
    w.add_argument("--no-interference", action="store_true", help="skip link crossing checks")
    common(w)

    d = sub.add_parser("datasheet", help="guaranteed force/torque, resolution, GII vs "
                                         "commercial devices")
    d.add_argument("--points", default="5", help="samples per axis of the dexterous box (5)")
    d.add_argument("--tilt", default="30", help="tilt (deg) of the orientation set (30)")
    common(d)
    return p


# -- argument checks ------------------------------------------------------------------------
def _number(name: str, text, *, positive=False, lo=None, hi=None, integer=False):
    try:
        v = int(text) if integer else float(text)
    except (TypeError, ValueError):
        raise UsageError(f"argument {name}: expected a {'whole ' if integer else ''}number, "
                         f"got {text!r}") from None
    if not math.isfinite(v):
        raise UsageError(f"argument {name}: must be finite, got {text!r}")
    if positive and v <= 0:
        raise UsageError(f"argument {name}: must be positive, got {text!r}")
    if lo is not None and v < lo:
        raise UsageError(f"argument {name}: must be >= {lo}, got {text!r}")
    if hi is not None and v >= hi:
        raise UsageError(f"argument {name}: must be < {hi}, got {text!r}")
    return v


def _choice(name: str, value, allowed):
    if value not in allowed:
        raise UsageError(f"argument {name}: unknown value {value!r} (choose from "
                         f"{', '.join(allowed)})")
    return value


def _check_outputs(args):
    """Fail before computing if --json or --out cannot be written (an empty path, a
    directory for --json, a file for --out, a read-only or /proc location, ...)."""
    from twin._outputs import output_file_problem, writable_dir

    if args.json is not None:
        reason = output_file_problem(args.json)
        if reason is not None:
            raise UsageError(f"argument --json: cannot write {args.json!r} ({reason})")
    if args.out is not None:
        reason = writable_dir(args.out)
        if reason is not None:
            raise UsageError(f"argument --out: cannot write into {args.out!r} ({reason})")


def _clean(obj):
    """JSON-safe copy: drops keys starting with '_', numpy to Python, non-finite to None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _emit(args, report, plot):
    from twin._outputs import remove_broken, write_text_atomic

    if args.json is not None:
        # Atomic: a full disk leaves the previous file or none, never a 0-byte one.
        write_text_atomic(args.json, json.dumps(_clean(report), indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.out is not None:
        before = {p: p.stat().st_mtime_ns for p in Path(args.out).glob("*.png")}
        try:
            for p in plot(report, args.out):
                print(f"wrote {p}")
        except BaseException as exc:
            for p in Path(args.out).glob("*.png"):  # the figure being written when it failed
                if before.get(p) != _mtime(p):
                    _remove_unreadable_png(p, remove_broken)
            if isinstance(exc, OSError) and not exc.filename:
                exc.filename = args.out
            raise


def _mtime(p: Path):
    try:
        return p.stat().st_mtime_ns
    except OSError:
        return None


def _remove_unreadable_png(p: Path, remove_broken) -> None:
    if remove_broken(p):
        return
    try:
        with p.open("rb") as fh:
            fh.seek(-12, os.SEEK_END)
            complete = fh.read(12).endswith(b"IEND\xaeB`\x82")
        if not complete:
            p.unlink()
    except OSError:
        pass


# -- sub-commands ---------------------------------------------------------------------------
def _optimize(args):
    from . import plots, table31
    from .culling import CLI_BOUNDS
    from .planar import table_3_1_grid

    device = _choice("--device", getattr(args, "device", "five-bar"), ("five-bar", "master"))
    if device == "master":
        return _optimize_master(args)
    preset = _choice("--preset", args.preset, tuple(table31.PRESETS))
    wname = _choice("--workspace", args.workspace, table31.WORKSPACES)
    bound = _choice("--bound", args.bound, CLI_BOUNDS)
    step, scale = table31.PRESETS[preset]
    if args.resolution is not None:
        step = _number("--resolution", args.resolution, positive=True)
    if step < 0.001:
        raise UsageError(f"argument --resolution: {step} m would give more than 10^8 designs; "
                         f"use >= 0.001")
    wstep = _number("--workspace-step", args.workspace_step, positive=True)
    if wstep < 0.0005:
        raise UsageError("argument --workspace-step: use >= 0.0005 m")
    grid = table_3_1_grid(step, scale)
    W = table31.workspace(wname, wstep)
    # Measured: ~0.5 us and ~25 B per singular-value evaluation (design x point of W) of
    # the exhaustive search; the culling alone evaluates >= 10x fewer.
    evals = grid.size * len(W) / (10.0 if args.no_verify else 1.0)
    _budget("--resolution" if args.resolution is not None else "--workspace-step",
            f"{grid.size:,} designs x {len(W):,} points of W", 2e8 + 40.0 * grid.size
            + 25.0 * evals, 5.0 + 0.6e-6 * evals)
    _check_outputs(args)
    rep = table31.run(grid, W, include_waist=args.include_waist, bound=bound,
                      verify=not args.no_verify)
    rep["preset"], rep["workspace_name"] = preset, wname
    o = rep["optimum"]
    cm = " ".join(f"{k}={100 * v:.1f}" for k, v in o.items())
    print(f"optimum (cm): {cm}  GII {rep['gii']:.6f}  [{grid.size} designs, W '{wname}' "
          f"{len(W)} points, working mode {tuple(rep['working_mode'])}]")
    ev = rep["evaluations"]
    print(f"culling: {ev['culling']} singular-value evaluations, {rep['iterations']} "
          f"iterations, {rep['seconds']['culling']:.2f} s")
    if bound != "tight":
        print(f"evaluations side by side: ({bound}) {ev['culling']}, tight {ev['tight']}"
              + (f", exhaustive {ev['exhaustive']} ({ev['ratio']:.1f}x and "
                 f"{ev['ratio_tight']:.1f}x)" if "exhaustive" in rep else ""))
    if bound == "tight":
        sec = rep["seconds"]
        print(f"evaluations side by side: tight {ev['culling']} ({ev['box']} box + "
              f"{ev['point']} point; {ev['arm']} arm tabulations), (2.21) {ev['2.21']}"
              + (f", exhaustive {ev['exhaustive']}" if "exhaustive" in rep else "")
              + f"; {sec['culling']:.2f} s vs {sec['2.21']:.2f} s")
    if "exhaustive" in rep:
        ex = rep["exhaustive"]
        print(f"exhaustive: GII {ex['gii']:.6f}, equal to culling: {ex['equal']}; "
              f"{ev['exhaustive']} evaluations ({ev['ratio']:.1f}x), "
              f"{rep['seconds']['exhaustive']:.2f} s")
    th = rep["thesis"]
    rank = f", rank {th['rank']}" if "rank" in th else ""
    print(f"Table 3.1 optimum (1.5, 7.5, 9, 9, 7.5) cm: GII {th['gii']:.6f} on this W{rank}; "
          f"the prototype's (2.4, 17, 23, 23, 17) cm: GII {rep['prototype']['gii']:.6f}")
    _emit(args, rep, plots.optimize)


def _optimize_master(args):
    from . import master

    if args.out is not None:
        raise UsageError("argument --out: no figures for --device master (use --json)")
    _check_outputs(args)
    rep = master.optimise()
    mm = " ".join(f"{k}={1000 * v:.0f}" for k, v in rep["optimum"].items())
    pm = " ".join(f"{k}={1000 * v:.0f}" for k, v in rep["prototype"]["lengths"].items())
    ev = rep["evaluations"]
    print(f"optimum (mm): {mm}  GII {rep['gii']:.4f}")
    print(f"prototype (mm): {pm}  GII {rep['prototype']['gii']:.4f}")
    print(f"culling (2.21): {ev['culling']} evaluations (exhaustive {ev['exhaustive']}, "
          f"{ev['exhaustive'] / ev['culling']:.0f}x), {rep['seconds']:.1f} s")
    print(f"{'':24s} {'optimum':>10s} {'prototype':>10s}")
    so, sp = rep["datasheet"]["optimum"], rep["datasheet"]["prototype"]
    for label, f in (("force, drives (N)", lambda d: d["drives"]["force"]),
                     ("force, peak (N)", lambda d: d["peak"]["force"]),
                     ("moment perp., drives", lambda d: 1000 * d["drives"]["torque_transverse"]),
                     ("moment axial, drives", lambda d: 1000 * d["drives"]["torque"]),
                     ("resolution (mm)", lambda d: 1000 * d["resolution"]["position"]),
                     ("resolution (deg)", lambda d: math.degrees(d["resolution"]["orientation"])),
                     ("GII (625 poses)", lambda d: d["gii"])):
        print(f"{label:24s} {f(so):10.4g} {f(sp):10.4g}")
    bs = rep["box_scale"]
    print(f"{'box scale':24s} {bs['optimum']:10.4g} {bs['prototype']:10.4g}")
    print("(moments in mN m)")
    for r in rep["rows"]:
        t = "-" if r["torque"] is None else f"{1000 * r['torque']:.3g}"
        print(f"  {r['device']:32s} {r['force']:8.3g} N {t:>8s} mN m  {r['source']}")
    _emit(args, rep, lambda report, out: [])


def _lengths(text):
    parts = text.split(",")
    if len(parts) != 5:
        raise UsageError(f"argument --lengths: expected l1,l2,l3,l4,l5 (m), got {text!r}")
    vals = [_number("--lengths", t, lo=0.0) for t in parts]
    if any(v <= 0 for v in vals[1:]):
        raise UsageError("argument --lengths: l2..l5 must be positive")
    return tuple(vals)


def _ellipses(args):
    from . import ellipses, plots

    lengths = None if args.lengths is None else _lengths(args.lengths)
    reading = _choice("--reading", args.reading, tuple(ellipses.READINGS))
    y = _number("--y", args.y, positive=True)
    x_max = _number("--x-max", args.x_max, positive=True)
    n = _number("--points", args.points, integer=True, lo=3)
    # Measured at 10^6 points: 0.36 GB and 3 s, 16 s with --json and --out.
    writes = args.json is not None or args.out is not None
    _budget("--points", f"{n:,} points", 6e7 + 400.0 * n,
            1.0 + (16e-6 if writes else 3e-6) * n)
    _check_outputs(args)
    try:
        rep = ellipses.report(reading, lengths, y=y, x_max=x_max, n=n)
    except ValueError as exc:
        raise UsageError(f"argument --x-max: {exc}") from None
    pr = rep["readings"]["printed"]
    print(f"printed (1.5, 10, 7, 5, 6) cm with (3.139)-(3.140): reach on y = {y} m is "
          f"[{pr['reach_interval'][0]:.4f}, {pr['reach_interval'][1]:.4f}] m; "
          f"x = {list(ellipses.FIGURE_2_2_X)} reachable: {pr['reaches']}")
    print(f"reading '{rep['reading']}': GII on |x| <= {x_max} m = {rep['gii']:.4f} "
          f"(inscribed r {rep['inscribed_radius']:.4f} at x = {rep['x_at_sigma_min']:+.3f}, "
          f"circumscribed r {rep['circumscribed_radius']:.4f} at x = "
          f"{rep['x_at_sigma_max']:+.3f} m); 1/K in [{rep['worst_local_isotropy']:.4f}, "
          f"{rep['best_local_isotropy']:.4f}]")
    for e in rep["figure_2_2"]:
        if e["reachable"]:
            print(f"  x = {e['x']:+.3f} m: semi-axes {e['sigma_max']:.4f}, {e['sigma_min']:.4f} "
                  f"N m/N, K = {e['condition']:.3f}")
        else:
            print(f"  x = {e['x']:+.3f} m: out of reach")
    _emit(args, rep, plots.ellipses)


def _workspace(args):
    from . import plots
    from . import workspace as ws

    step = _number("--resolution", args.resolution, positive=True)
    if step < 0.004:
        raise UsageError("argument --resolution: use >= 0.004 m (finer grids exceed memory)")
    margin = _number("--margin", args.margin, lo=0.0, hi=1.0)
    tilt = _number("--tilt", args.tilt, lo=0.0, hi=90.0)
    _check_outputs(args)
    c = ws.Constraints(margin=margin, interference=not args.no_interference)
    rep = ws.report(step=step, constraints=c, tilt_deg=tilt)
    b, lb, lt = rep["dexterous_box"], rep["largest_box"], rep["largest_box_tilted"]
    print(f"volume at the home orientation: {1e3 * rep['volume']:.2f} L (voxels {step} m), "
          f"{1e3 * rep['volume_pappus']:.2f} L (Pappus)")
    print(f"dexterous box 160 x 100 x 100 mm about {b['center']} m: fits {b['fits']}, "
          f"over +-{tilt:g} deg tilts {b['fits_tilted']}")
    mm = " x ".join(f"{1000 * v:.0f}" for v in lb["size"])
    mmt = " x ".join(f"{1000 * v:.0f}" for v in lt["size"])
    print(f"largest box of its proportions: {mm} mm (scale {lb['scale']:.3f}); "
          f"over the tilts: {mmt} mm (scale {lt['scale']:.3f})")
    _emit(args, rep, plots.workspace)


def _datasheet(args):
    from . import datasheet, plots

    n = _number("--points", args.points, integer=True, lo=2)
    tilt = _number("--tilt", args.tilt, lo=0.0, hi=90.0)
    poses = 5 * n ** 3  # the dexterous box: n per axis, five orientations
    # Measured up to 320,000 poses: 1.5 kB and 90 us per pose over a 0.23 GB, 12 s base.
    _budget("--points", f"{n} per axis ({poses:,} poses)", 2.3e8 + 1600.0 * poses,
            12.0 + 90e-6 * poses)
    _check_outputs(args)
    try:
        rep = datasheet.report(n=n, tilt_deg=tilt)
    except ValueError as exc:
        raise UsageError(f"argument --tilt: {exc}") from None
    print(datasheet.table(rep))
    _emit(args, rep, plots.datasheet)


def run(args) -> int:
    """Execute ``twin design ...``; returns the exit code (0 ok, 1 runtime failure such as a
    full disk, 2 bad input)."""
    cmd = getattr(args, "design_command", None)
    prog = f"twin design {cmd}" if cmd else "twin design"
    if cmd is None:
        print(f"{prog}: error: a sub-command is required: {', '.join(COMMANDS)} "
              f"(see twin design --help)", file=sys.stderr)
        return 2
    out = Path(args.out) if getattr(args, "out", None) else None
    created = out is not None and not out.exists()
    try:
        {"optimize": _optimize, "ellipses": _ellipses, "workspace": _workspace,
         "datasheet": _datasheet}[cmd](args)
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing: a runtime failure
        where = f": {exc.filename!r}" if exc.filename else ""
        print(f"{prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    finally:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # no empty folder left by a failed or refused command
    return 0
