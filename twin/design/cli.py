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
    o.add_argument("--bound", default="2.21", help="bound update: 2.21 (default) or 2.16")
    o.add_argument("--include-waist", action="store_true",
                   help="3-DOF design matrix (adds the waist's singular value)")
    o.add_argument("--no-verify", action="store_true", help="skip the exhaustive search")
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
    """Fail before computing if --json or --out cannot be written."""
    if args.json:
        path = Path(args.json)
        parent = path.parent if str(path.parent) else Path(".")
        if path.is_dir():
            raise UsageError(f"argument --json: {args.json!r} is a directory")
        if not parent.is_dir() or not os.access(parent, os.W_OK) or (
                path.exists() and not os.access(path, os.W_OK)):
            raise UsageError(f"argument --json: cannot write {args.json!r}")
    if args.out:
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError:
            raise UsageError(f"argument --out: cannot create directory {args.out!r}") from None
        if not out.is_dir() or not os.access(out, os.W_OK):
            raise UsageError(f"argument --out: cannot write into {args.out!r}")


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
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(_clean(report), fh, indent=1)
            fh.write("\n")
        print(f"wrote {args.json}")
    if args.out:
        for p in plot(report, args.out):
            print(f"wrote {p}")


# -- sub-commands ---------------------------------------------------------------------------
def _optimize(args):
    from . import plots, table31
    from .culling import BOUNDS
    from .planar import table_3_1_grid

    preset = _choice("--preset", args.preset, tuple(table31.PRESETS))
    wname = _choice("--workspace", args.workspace, table31.WORKSPACES)
    bound = _choice("--bound", args.bound, BOUNDS)
    step, scale = table31.PRESETS[preset]
    if args.resolution is not None:
        step = _number("--resolution", args.resolution, positive=True)
    if step < 0.001:
        raise UsageError(f"argument --resolution: {step} m would give more than 10^8 designs; "
                         f"use >= 0.001")
    wstep = _number("--workspace-step", args.workspace_step, positive=True)
    if wstep < 0.0005:
        raise UsageError("argument --workspace-step: use >= 0.0005 m")
    _check_outputs(args)
    grid = table_3_1_grid(step, scale)
    W = table31.workspace(wname, wstep)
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
    _check_outputs(args)
    try:
        rep = datasheet.report(n=n, tilt_deg=tilt)
    except ValueError as exc:
        raise UsageError(f"argument --tilt: {exc}") from None
    print(datasheet.table(rep))
    _emit(args, rep, plots.datasheet)


def run(args) -> int:
    """Execute ``twin design ...``; returns the exit code (0 ok, 2 bad input)."""
    cmd = getattr(args, "design_command", None)
    prog = f"twin design {cmd}" if cmd else "twin design"
    if cmd is None:
        parser = getattr(args, "_design_parser", None)
        if parser is not None:
            parser.print_help(sys.stderr)
        return 2
    try:
        {"optimize": _optimize, "ellipses": _ellipses, "workspace": _workspace,
         "datasheet": _datasheet}[cmd](args)
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0
