"""``twin study delay``: every architecture through the channel at growing delays.

The grid (issue 11; docs/network.md, The delay study): scenarios ``contact`` and
``free-motion`` (with ``feedback=true``: every architecture renders a force) x
architectures ``direct``, ``wave``, ``tdpa`` x round trip delays {0, 10, 50, 100, 250,
500} ms x loss {0, 0.1} (each way) x jitter {0, 5} ms (each way): 144 cells, each one run
of the scenario (its file's duration unless ``--duration``; ``--set KEY=VALUE`` sets a
parameter of every cell, e.g. ``--scenarios contact --set force_scale=0.1``) kept in memory
(``twin.teleop.RowsSink``: no log written), measured by ``twin.study.measures``.

Writes under ``--out DIR`` (default ``renders/study/delay``): ``study.json`` (or
``--json FILE``: a list, one row per cell: the cell's keys, ``status``, ``error``,
``wall_s`` and the network measures), ``study.md`` (the tables; an unstable cell's
failed checks in brackets, twin.study.measures) and ``study.html``
(self-contained: plotly inlined; per architecture, each metric against the delay).  The
table and the plots are made from the rows alone.

Cells run in a pool of worker processes (``--workers``, default one per core), each
loading the compiled kernels once; the rows are in the grid's order whatever finished
first, and a cell's row depends only on its parameters (the scenario's seed).

Wiring (twin/cli.py): ``add_parser(sub)`` on ``twin``'s sub-parsers, ``return run(args)``
when ``args.command == "study"``.  Only argparse and the standard library are imported at
module level.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

SCENARIOS = ("contact", "free-motion")
ARCHITECTURES = ("direct", "wave", "tdpa")
DELAYS_MS = (0.0, 10.0, 50.0, 100.0, 250.0, 500.0)
LOSSES = (0.0, 0.1)
JITTERS_MS = (0.0, 5.0)
#: The keys of a cell, in the row's order.
CELL_KEYS = ("scenario", "architecture", "delay_ms", "loss", "jitter_ms")
#: The network measures every row has (twin.study.measures), None when the cell failed.
MEASURE_KEYS = ("stable", "passive", "energy_min_J", "position_rms_m", "position_lag_s",
                "force_error_rms_N", "oscillation_amplitude", "transparency",
                "stiffness_perceived_N_m", "stiffness_environment_N_m", "transparency_held",
                "stiffness_held_perceived_N_m", "stiffness_held_environment_N_m")
MAX_WORKERS = 64
DEFAULT_OUT = "renders/study/delay"


class StudyError(ValueError):
    """Bad input of ``twin study``: one line naming the argument, exit code 2."""

    exit_code = 2


# -- the grid -------------------------------------------------------------------------------
def cells(scenarios=SCENARIOS, architectures=ARCHITECTURES, delays_ms=DELAYS_MS,
          losses=LOSSES, jitters_ms=JITTERS_MS) -> list[dict]:
    """Every cell of the grid, scenario-major, jitter fastest."""
    return [dict(zip(CELL_KEYS, (s, a, float(d), float(p), float(j)), strict=True))
            for s in scenarios for a in architectures for d in delays_ms for p in losses
            for j in jitters_ms]


def overrides(cell: dict, extra: tuple[str, ...] = ()) -> list[str]:
    """The ``--set`` overrides of a cell (free-motion renders a force: feedback=true),
    after the study's own ``extra`` ones (``--set``: the cell's keys win)."""
    sets = list(extra) + [f"architecture={cell['architecture']}",
                          f"delay_ms={cell['delay_ms']:g}", f"loss={cell['loss']:g}",
                          f"jitter_ms={cell['jitter_ms']:g}"]
    if cell["scenario"] == "free-motion":
        sets.append("feedback=true")
    return sets


def cell_parameters(cell: dict, duration: float | None = None,
                    extra: tuple[str, ...] = ()) -> dict:
    """The cell's validated scenario parameters (``twin.scenarios.parameters``)."""
    from twin import scenarios

    return scenarios.parameters(cell["scenario"], overrides(cell, extra), duration)


# -- one cell -------------------------------------------------------------------------------
def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_cell(cell: dict, duration: float | None = None, extra: tuple[str, ...] = ()) -> dict:
    """Run one cell in this process, in memory; ``{"status", "error", "network"}`` (the
    summary's ``network`` measures, or ``network_measures`` of the rows when the summary
    has none; the run's watchdog trips applied: ``measures.with_watchdog``).  ``extra``:
    the study's ``--set`` overrides.  A run that raises is status "error" with its one
    line."""
    import shutil
    import tempfile

    from twin.teleop.run import RowsSink, run_scenario

    params = cell_parameters(cell, duration, extra)
    tmp = Path(tempfile.mkdtemp(prefix="twin-study-"))
    try:
        sink = RowsSink()
        summary = run_scenario(cell["scenario"], params, tmp, progress=False, sink=sink)
        net = summary.get("network")
        if net is None:
            from .measures import network_measures

            run = sink.run(summary["status"])
            net = network_measures(run.rows(), run.layout, params, scenario=cell["scenario"])
        from .measures import with_watchdog

        net = with_watchdog(net, int(summary.get("watchdog_trips") or 0))
        return {"status": summary["status"], "error": None, "network": net}
    except Exception as exc:  # noqa: BLE001 - the cell fails, the study goes on
        return {"status": "error", "error": _one_line(exc), "network": None}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def make_row(cell: dict, result: dict, wall_s: float) -> dict:
    """The JSON row of a cell: its keys, status, error, wall time (s), the measures."""
    row = {k: cell[k] for k in CELL_KEYS}
    row.update(status=result.get("status", "error"), error=result.get("error"),
               wall_s=wall_s)
    net = result.get("network") or {}
    for k in MEASURE_KEYS:
        row[k] = net.get(k)
    for k, v in net.items():  # the rest: settings, growth, tolerances
        row.setdefault(k, v)
    return row


def _timed(runner, cell, duration, extra=()):
    t0 = time.perf_counter()
    res = runner(cell, duration, tuple(extra))
    return res, time.perf_counter() - t0


def _warm_worker() -> None:
    """Load the simulator and the compiled kernels once per worker (a 10-tick run)."""
    run_cell({"scenario": "contact", "architecture": "direct", "delay_ms": 0.0, "loss": 0.0,
              "jitter_ms": 0.0}, 0.01)


def run_study(grid: list[dict], duration: float | None = None, workers: int = 1,
              runner=None, progress=None, extra: tuple[str, ...] = ()) -> list[dict]:
    """The rows of ``grid``, in its order.  ``runner(cell, duration, extra) -> result``
    (default ``run_cell``; a module-level function when ``workers > 1``: it is sent to
    the worker processes); ``extra``: ``--set`` overrides of every cell;
    ``progress(done, total)`` after each cell."""
    runner = run_cell if runner is None else runner
    rows: list[dict | None] = [None] * len(grid)
    done = 0
    if workers <= 1 or len(grid) <= 1:
        for i, cell in enumerate(grid):
            rows[i] = make_row(cell, *_timed(runner, cell, duration, extra))
            done += 1
            if progress:
                progress(done, len(grid))
        return rows  # type: ignore[return-value]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    init = _warm_worker if runner is run_cell else None
    with ProcessPoolExecutor(max_workers=min(workers, len(grid)),
                             mp_context=mp.get_context("spawn"), initializer=init) as pool:
        futures = {pool.submit(_timed, runner, cell, duration, tuple(extra)): i
                   for i, cell in enumerate(grid)}
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    res, wall = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker died
                    res, wall = {"status": "error", "error": _one_line(exc)}, None
                rows[i] = make_row(grid[i], res, wall)
                done += 1
                if progress:
                    progress(done, len(grid))
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return rows  # type: ignore[return-value]


# -- the table ------------------------------------------------------------------------------
def _fmt(v, scale=1.0, digits=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    return f"{v * scale:.{digits}g}"


def stable_up_to(rows: list[dict], scenario: str, architecture: str) -> dict:
    """Over the cells of ``scenario`` and ``architecture``: the largest delay (ms) up to
    which every cell (every loss and jitter) is stable, the first delay with an unstable
    (or failed) cell, and the same for passive."""
    out = {}
    for key in ("stable", "passive"):
        by_delay: dict[float, bool] = {}
        for r in rows:
            if r["scenario"] == scenario and r["architecture"] == architecture:
                ok = r["status"] == "completed" and r.get(key) is True
                by_delay[r["delay_ms"]] = by_delay.get(r["delay_ms"], True) and ok
        upto, first = None, None
        for d in sorted(by_delay):
            if by_delay[d] and first is None:
                upto = d
            elif not by_delay[d] and first is None:
                first = d
        out[f"{key}_up_to_ms"], out[f"first_not_{key}_ms"] = upto, first
    return out


def markdown(rows: list[dict], margin: dict | None = None, wall_s: float | None = None,
             command: str = "twin study delay") -> str:
    """The study's Markdown: a summary (stable/passive up to which delay) and one table
    per scenario, from the rows alone."""
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    arch = list(dict.fromkeys(r["architecture"] for r in rows))
    lines = [f"Made by `{command}`: {len(rows)} cells"
             + (f", {wall_s:.0f} s wall time" if wall_s is not None else "") + "."]
    if margin is not None:
        lines += ["", f"Delay margin of the direct loop (twin/study/stability.py): "
                      f"T* = {margin['delay_margin_s'] * 1e3:.3g} ms round trip (loop gain "
                      f"{margin['gain_N_m']:.4g} N/m, master side {margin['mass_kg']:.3g} "
                      f"kg, {margin['damping_N_s_m']:.3g} N s/m, "
                      f"{margin['stiffness_N_m']:.3g} N/m; crossover "
                      f"{_fmt(margin['crossover_rad_s'])} rad/s)."]
    lines += ["", "| scenario | architecture | stable up to (ms) | first unstable (ms) | "
                  "passive up to (ms) | first not passive (ms) |", "|---|---|---|---|---|---|"]
    for s in scen:
        for a in arch:
            u = stable_up_to(rows, s, a)
            lines.append(f"| {s} | {a} | {_fmt(u['stable_up_to_ms'])} | "
                         f"{_fmt(u['first_not_stable_ms'])} | {_fmt(u['passive_up_to_ms'])} | "
                         f"{_fmt(u['first_not_passive_ms'])} |")
    head = ("| architecture | delay (ms) | loss | jitter (ms) | stable | passive | "
            "E min (mJ) | position RMS (mm) | lag (ms) | force error RMS (N) | "
            "force osc. (N) | transparency (loading) | transparency (held) |")
    for s in scen:
        lines += ["", f"### {s}", "", head, "|" + "---|" * 13]
        for r in rows:
            if r["scenario"] != s:
                continue
            osc = (r.get("oscillation_amplitude") or {}).get("force_N")
            why = (r.get("stability") or {}).get("reasons") or []
            stable = _fmt(r["stable"]) + (f" ({', '.join(why)})" if why and
                                          r["stable"] is False else "")
            status = "" if r["status"] == "completed" else f" ({r['status']})"
            lines.append(
                f"| {r['architecture']}{status} | {r['delay_ms']:g} | {r['loss']:g} | "
                f"{r['jitter_ms']:g} | {stable} | {_fmt(r['passive'])} | "
                f"{_fmt(r['energy_min_J'], 1e3)} | {_fmt(r['position_rms_m'], 1e3)} | "
                f"{_fmt(r['position_lag_s'], 1e3)} | {_fmt(r['force_error_rms_N'])} | "
                f"{_fmt(osc)} | {_fmt(r['transparency'])} | "
                f"{_fmt(r.get('transparency_held'))} |")
    return "\n".join(lines) + "\n"


# -- the plots ------------------------------------------------------------------------------
#: (row key, axis title, scale, log axis) of each panel after the stable/passive one.
PANELS = (("energy_min_J", "E min (mJ)", 1e3, False),
          ("position_rms_m", "position RMS (mm)", 1e3, True),
          ("force_error_rms_N", "force error RMS (N)", 1.0, True),
          ("transparency", "transparency (loading slopes)", 1.0, False),
          ("transparency_held", "transparency (held)", 1.0, False))


def figure(rows: list[dict], architecture: str):
    """The plotly figure of one architecture: the fraction of stable and of passive cells
    (over loss and jitter) and each metric of ``PANELS`` against the delay, one line per
    scenario and channel (loss, jitter)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rs = [r for r in rows if r["architecture"] == architecture]
    titles = ["stable / passive (fraction of the channels)"] + [p[1] for p in PANELS]
    fig = make_subplots(rows=len(titles), cols=1, shared_xaxes=True, subplot_titles=titles,
                        vertical_spacing=0.05)
    delays = sorted({r["delay_ms"] for r in rs})
    xs = [f"{d:g}" for d in delays]  # evenly spaced: 0 to 500 ms on one axis
    for s in dict.fromkeys(r["scenario"] for r in rs):
        for key, dash in (("stable", "solid"), ("passive", "dot")):
            ys = []
            for d in delays:
                cell = [r for r in rs if r["scenario"] == s and r["delay_ms"] == d]
                ys.append(sum(1 for r in cell if r.get(key) is True) / len(cell))
            fig.add_trace(go.Scatter(x=xs, y=ys, name=f"{s}: {key}", mode="lines+markers",
                                     line={"dash": dash}), row=1, col=1)
    channels = list(dict.fromkeys((r["scenario"], r["loss"], r["jitter_ms"]) for r in rs))
    for n, (s, loss, jit) in enumerate(channels):
        cell = {r["delay_ms"]: r for r in rs if (r["scenario"], r["loss"], r["jitter_ms"])
                == (s, loss, jit)}
        group = f"{s}, loss {loss:g}, jitter {jit:g} ms"
        for p, (key, _, scale, _) in enumerate(PANELS, start=2):
            ys = []
            for d in delays:
                v = cell.get(d, {}).get(key)
                ys.append(None if v is None else v * scale)
            fig.add_trace(go.Scatter(x=xs, y=ys, name=group, legendgroup=group,
                                     showlegend=p == 2, mode="lines+markers",
                                     marker={"color": _COLOURS[n % len(_COLOURS)]},
                                     line={"color": _COLOURS[n % len(_COLOURS)]}),
                          row=p, col=1)
    for p, (_, _, _, log) in enumerate(PANELS, start=2):
        if log:
            fig.update_yaxes(type="log", row=p, col=1)
    fig.update_xaxes(title_text="round trip delay (ms)", row=len(titles), col=1)
    fig.update_layout(height=260 * len(titles), template="plotly_white",
                      title=f"{architecture}: the network measures against the delay",
                      margin={"l": 70, "r": 20, "t": 80, "b": 45})
    return fig


_COLOURS = ("#636EFA", "#EF553B", "#00CC96", "#AB63FA", "#FFA15A", "#19D3F3", "#FF6692",
            "#B6E880")


def html(rows: list[dict], table_md: str, source: str) -> str:
    """The self-contained page: plotly.js inlined once, one figure per architecture."""
    from html import escape

    from plotly.offline import get_plotlyjs

    from twin.report.html import CONFIG, CSS

    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
             f"<title>twin study delay</title><style>{CSS}</style>",
             f"<script>{get_plotlyjs()}</script></head><body>",
             "<h1>Network teleoperation: the delay study</h1>",
             f"<p>Made from the study's rows alone: <code>{escape(source)}</code>. "
             "Plots: drag to zoom, double-click to reset, click a legend entry to hide a "
             "trace.</p>", f"<pre>{escape(table_md.split(chr(10) + '### ')[0])}</pre>"]
    for n, a in enumerate(dict.fromkeys(r["architecture"] for r in rows)):
        spec = figure(rows, a).to_json(validate=False).replace("</", "<\\/")
        parts.append(f"<h2>{escape(a)}</h2><div id='fig-{n}' class='plot'></div>"
                     f"<script>(function(){{var f={spec};Plotly.newPlot('fig-{n}',f.data,"
                     f"f.layout,{CONFIG});}})();</script>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_outputs(rows: list[dict], out: Path, json_path: Path | None = None,
                  margin: dict | None = None, wall_s: float | None = None,
                  command: str = "twin study delay") -> tuple[Path, Path, Path]:
    """Write the rows (JSON), the Markdown table and the HTML page; their paths."""
    from twin._outputs import write_text_atomic

    out = Path(out)
    json_path = out / "study.json" if json_path is None else Path(json_path)
    write_text_atomic(json_path, json.dumps(rows, indent=1, allow_nan=False) + "\n")
    md = markdown(rows, margin, wall_s, command)
    write_text_atomic(out / "study.md", md)
    write_text_atomic(out / "study.html", html(rows, md, json_path.name))
    return json_path, out / "study.md", out / "study.html"


# -- the command ----------------------------------------------------------------------------
def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``study`` (with its one study, ``delay``) to ``twin``'s sub-parsers."""
    p = subparsers.add_parser("study", help="studies of many runs: delay (the network)",
                              description="Studies of the network teleoperation "
                                          "(docs/network.md).")
    sub = p.add_subparsers(dest="study", metavar="STUDY")
    d = sub.add_parser(
        "delay", help="every architecture at growing delay, loss and jitter",
        description="Run contact and free-motion for each architecture at each round trip "
                    "delay, loss and jitter (144 cells by default); write DIR/study.json, "
                    "DIR/study.md and DIR/study.html (docs/network.md).")
    d.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help="output directory (default %(default)s)")
    d.add_argument("--json", metavar="FILE", help="the rows (default DIR/study.json)")
    d.add_argument("--scenarios", metavar="LIST", default=",".join(SCENARIOS),
                   help="comma-separated (default %(default)s)")
    d.add_argument("--architectures", metavar="LIST", default=",".join(ARCHITECTURES),
                   help="comma-separated (default %(default)s)")
    d.add_argument("--delays", metavar="MS", default=",".join(f"{v:g}" for v in DELAYS_MS),
                   help="round trip delays (ms), comma-separated (default %(default)s)")
    d.add_argument("--loss", metavar="LIST", default=",".join(f"{v:g}" for v in LOSSES),
                   help="loss rates each way, comma-separated (default %(default)s)")
    d.add_argument("--jitter", metavar="MS", default=",".join(f"{v:g}" for v in JITTERS_MS),
                   help="mean jitter each way (ms), comma-separated (default %(default)s)")
    d.add_argument("--duration", metavar="S",
                   help="simulated seconds of every run (default: each scenario's file)")
    d.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   dest="sets", help="a scenario parameter of every cell (repeatable; "
                                     "the cell's own architecture, delay, loss and jitter "
                                     "win), e.g. --scenarios contact --set force_scale=0.1")
    d.add_argument("--workers", metavar="N", help="worker processes (default: one per core)")
    d.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def _names(arg: str, text: str, known: tuple[str, ...]) -> list[str]:
    items = [x.strip() for x in str(text).split(",") if x.strip()]
    if not items:
        raise StudyError(f"{arg}: empty list")
    for x in items:
        if x not in known:
            raise StudyError(f"{arg}: unknown {x!r}; choose from {', '.join(known)}")
    return list(dict.fromkeys(items))


def _numbers(arg: str, text: str, lo: float, hi: float, what: str) -> list[float]:
    items = [x.strip() for x in str(text).split(",") if x.strip()]
    if not items:
        raise StudyError(f"{arg}: empty list")
    out = []
    for x in items:
        try:
            v = float(x)
        except ValueError:
            raise StudyError(f"{arg}: expected numbers, got {x!r}") from None
        if not (math.isfinite(v) and lo <= v <= hi):
            raise StudyError(f"{arg}: {x} is outside [{lo:g}, {hi:g}] ({what})")
        out.append(v)
    return list(dict.fromkeys(out))


def parse_grid(args) -> tuple[list[dict], float | None, int]:
    """(cells, duration, workers) of the arguments; StudyError for a bad value."""
    scen = _names("--scenarios", args.scenarios, SCENARIOS)
    arch = _names("--architectures", args.architectures, ARCHITECTURES)
    delays = _numbers("--delays", args.delays, 0.0, 2000.0, "round trip delay in ms")
    losses = _numbers("--loss", args.loss, 0.0, 0.9, "fraction of packets lost each way")
    jitters = _numbers("--jitter", args.jitter, 0.0, 500.0, "mean jitter in ms each way")
    duration = None
    if args.duration is not None:
        duration = _numbers("--duration", args.duration, 0.01, 600.0, "simulated s")[0]
    workers = os.cpu_count() or 1
    if args.workers is not None:
        try:
            workers = int(str(args.workers).strip())
        except ValueError:
            raise StudyError(f"--workers: expected a whole number, got {args.workers!r}"
                             ) from None
        if not 1 <= workers <= MAX_WORKERS:
            raise StudyError(f"--workers: {workers} is outside [1, {MAX_WORKERS}]")
    return cells(scen, arch, delays, losses, jitters), duration, workers


def run(args, runner=None) -> int:
    """``twin study delay``; ``runner`` replaces ``run_cell`` (the tests')."""
    if getattr(args, "study", None) != "delay":
        raise StudyError("a study is required: delay (see twin study --help)")
    from twin._outputs import output_file_problem, writable_dir

    grid, duration, workers = parse_grid(args)
    if not str(args.out).strip():
        raise StudyError("--out: empty path")
    extra = tuple(getattr(args, "sets", None) or ())
    for s in extra:
        if "=" not in s or not s.split("=", 1)[0].strip():
            raise StudyError(f"--set: expected KEY=VALUE, got {s!r}")
    if runner is None or extra:  # every cell's parameters, before anything runs
        from twin.scenarios.params import ParamError

        for cell in grid:
            try:
                cell_parameters(cell, duration, extra)
            except ParamError as e:
                if not extra:
                    raise
                raise StudyError(f"--set: {cell['scenario']}: {e}") from None
    reason = writable_dir(args.out)
    if reason is not None:
        raise StudyError(f"--out: cannot write into {str(args.out)!r} ({reason})")
    if args.json is not None:
        reason = output_file_problem(args.json)
        if reason is not None:
            raise StudyError(f"--json: cannot write {args.json!r} ({reason})")
    show = not args.quiet and sys.stderr.isatty()

    def progress(done, total):
        if show:
            el = time.perf_counter() - t0
            sys.stderr.write(f"\r  {done}/{total} cells, {el:.0f} s")
            sys.stderr.flush()

    if runner is None:
        from twin.sweep.runner import warm_kernels

        warm_kernels(grid[0]["scenario"], cell_parameters(grid[0], 0.01, extra),
                     lambda m: print(f"twin study: {m}", file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    rows = run_study(grid, duration, workers if runner is None else 1, runner, progress,
                     extra)
    wall = time.perf_counter() - t0
    if show:
        sys.stderr.write("\n")
    from .stability import direct_delay_margin

    # the margin of the loop the cells ran: a --set force_scale / position_scale applies
    scales = {k: float(v) for k, _, v in (e.partition("=") for e in extra)
              if k in ("force_scale", "position_scale")}
    paths = write_outputs(rows, Path(args.out), None if args.json is None else
                          Path(args.json), direct_delay_margin(**scales), wall,
                          command=_command(args))
    failed = sum(1 for r in rows if r["status"] != "completed")
    print(f"twin study delay: {len(rows)} cells, {failed} failed, on {workers} worker(s) in "
          f"{wall:.1f} s; {', '.join(str(p) for p in paths)}")
    if failed:
        first = next(r for r in rows if r["status"] != "completed")
        print(f"  first failed: {first['scenario']} {first['architecture']} "
              f"{first['delay_ms']:g} ms: {first['error']}", file=sys.stderr)
    return 1 if rows and failed == len(rows) else 0


def _command(args) -> str:
    parts = ["twin study delay"]
    defaults = {"scenarios": ",".join(SCENARIOS), "architectures": ",".join(ARCHITECTURES),
                "delays": ",".join(f"{v:g}" for v in DELAYS_MS),
                "loss": ",".join(f"{v:g}" for v in LOSSES),
                "jitter": ",".join(f"{v:g}" for v in JITTERS_MS)}
    for k, v in defaults.items():
        if getattr(args, k) != v:
            parts.append(f"--{k} {getattr(args, k)}")
    for s in getattr(args, "sets", None) or ():
        parts.append(f"--set {s}")
    if args.duration is not None:
        parts.append(f"--duration {args.duration}")
    if str(args.out) != DEFAULT_OUT:
        parts.append(f"--out {args.out}")
    return " ".join(parts)
