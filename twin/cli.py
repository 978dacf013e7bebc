"""Command line: ``twin check``, ``run``, ``design ...``, ``report``, ``render``.

One error contract for every command (docs/errors.md), enforced here by ``main``:

- exit 0: done; ``twin check`` exits 1 when a check fails;
- exit 2: bad input (an argument, a file, a key, an element): one line on stderr naming it;
- exit 1: a runtime failure (disk full, a model that does not compile, a corrupted input,
  or a bug: "internal error ... (rerun with --debug)"), one line; partial outputs are either
  finished and readable or removed;
- exit 130: Ctrl-C, at any moment (start-up included), one line; 143: SIGTERM, treated as
  an interruption (a run's log and summary both say "interrupted").

``twin --debug ...`` or ``TWIN_DEBUG=1`` prints the full traceback as well (the exit code
stays the same).  Only argparse and the standard library are imported before ``main``
installs its handlers; every command imports its modules inside ``main``.
"""

from __future__ import annotations

import os
import sys

DEBUG_ENV = "TWIN_DEBUG"
MEMORY_LIMIT_ENV, TIME_LIMIT_ENV = "TWIN_MEMORY_LIMIT_GB", "TWIN_TIME_LIMIT_S"
#: Default bounds on what one command may need before it is refused (exit 2).
MEMORY_LIMIT_GB, TIME_LIMIT_S = 4.0, 600.0
#: Measured on the reference runs (renders/*/): bytes of log per simulated second (the
#: contact scenario's 0.50 MB/s, with a margin) and simulated seconds per wall second.
LOG_BYTES_PER_S, RUN_REAL_TIME_FACTOR = 0.6e6, 5.0
#: Memory of a run: the simulator and compiled kernels, plus per-tick statistics (1 kHz).
RUN_BASE_BYTES, RUN_BYTES_PER_S = 4e8, 3e4
EXIT_OK, EXIT_RUNTIME, EXIT_USAGE, EXIT_SIGINT = 0, 1, 2, 130


class UsageError(ValueError):
    """Bad command-line input: one line naming the argument, exit code 2."""

    exit_code = 2


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as an interruption (a KeyboardInterrupt) wherever it arrives."""

    signum = 15


#: Error classes of modules that do not set ``exit_code`` themselves, by (module, name),
#: so that classifying an error imports nothing.  Their messages name the culprit.
_USAGE_ERRORS = {("twin.render", "RenderError"), ("twin.render.replay", "ReplayError"),
                 ("twin.log.schemas", "LogFormatError"), ("twin.scenarios.params", "ParamError"),
                 ("twin.design.cli", "UsageError")}
_RUNTIME_ERRORS = {("twin.log.codec", "CodecError"), ("twin.log.schemas", "LogValidationError"),
                   ("twin.sim.models", "ModelError"), ("mujoco", "FatalError"),
                   ("mujoco", "UnexpectedError")}


# -- size bounds ----------------------------------------------------------------------------
def _human_bytes(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def _human_seconds(s: float) -> str:
    for unit, scale in (("d", 86400), ("h", 3600), ("min", 60)):
        if s >= scale:
            return f"{s / scale:.3g} {unit}"
    return f"{s:.3g} s"


def limits() -> tuple[float, float]:
    """(memory bytes, wall seconds) a command may need: $TWIN_MEMORY_LIMIT_GB and
    $TWIN_TIME_LIMIT_S, defaults 4 GB and 600 s."""
    def env(name, default):
        try:
            v = float(os.environ.get(name, default))
        except ValueError:
            return default
        return v if v > 0 else default

    return env(MEMORY_LIMIT_ENV, MEMORY_LIMIT_GB) * 1e9, env(TIME_LIMIT_ENV, TIME_LIMIT_S)


def check_budget(argument: str, what: str, memory: float, seconds: float, exc=UsageError):
    """Refuse (raise ``exc``, one line with the estimate and the limits) when the estimated
    ``memory`` (bytes) or ``seconds`` of a command exceed ``limits()``."""
    mem_max, time_max = limits()
    if memory > mem_max or seconds > time_max:
        raise exc(f"argument {argument}: {what} needs about {_human_bytes(memory)} and "
                  f"{_human_seconds(seconds)}; the limit is {_human_bytes(mem_max)} and "
                  f"{_human_seconds(time_max)} (${MEMORY_LIMIT_ENV}, ${TIME_LIMIT_ENV})")


# -- parser ---------------------------------------------------------------------------------
def _parser():
    import argparse

    class Parser(argparse.ArgumentParser):
        def error(self, message):  # one line, not the usage block
            self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    p = Parser(prog="twin", description="Haptic teleoperation digital twin")
    p.add_argument("--debug", action="store_true",
                   help=f"show the full traceback of an error (or set {DEBUG_ENV}=1)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    c = sub.add_parser("check", help="one-screen summary of the kinematic self-checks")
    c.add_argument("--seed", type=int, default=0, help="seed of the sampled poses (default 0)")
    c.add_argument("--json", metavar="FILE", help="also write the checks as JSON to FILE")
    c.add_argument("--no-models", action="store_true",
                   help="only the analytic self-checks (skip the MuJoCo cross-checks)")
    from .design.cli import add_parser as add_design
    from .log.cli import add_parser as add_log
    from .render.cli import add_parser as add_render
    from .report.cli import add_parser as add_report

    add_design(sub)
    add_log(sub)
    from .sweep.cli import add_parser as add_sweep

    add_sweep(sub)
    from .study.delay import add_parser as add_study

    add_study(sub)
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
    r.add_argument("--fault", action="append", default=[],
                   metavar="KIND[:CHANNEL][=VALUE]@START-END",
                   help="script a fault, e.g. encoder-stuck:A2@0.2-0.4 (repeatable; kinds in "
                        "docs/teleop.md)")
    r.add_argument("--controller", action="append", default=[],
                   metavar="SIDE=PKG.MOD:NAME",
                   help="your controller of the master or slave side instead of the built-in "
                        "one, e.g. slave=examples.controllers.computed_torque:Controller "
                        "(repeatable, one per side; docs/teleop.md, Your controller)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--foxglove-rate", type=float, default=100.0, metavar="HZ",
                   help="rows per simulated second copied to the log's Foxglove topics "
                        "(default 100; 0: none, only the full-rate /ticks and /events)")
    r.add_argument("--exact-log", action="store_true",
                   help="keep every value of every tick bit for bit in the log (default: "
                        "to 2**-24 SI units, 0.06 um, 0.06 urad, ...; docs/logging.md, "
                        "Resolution)")
    lv = r.add_argument_group("live view (docs/teleop.md, Live view)")
    lv.add_argument("--live", action="store_true",
                    help="pace the run to the wall clock and serve it to Foxglove over "
                         "WebSocket (the log is written as usual)")
    lv.add_argument("--rate", type=float, metavar="R",
                    help="simulated seconds per wall second with --live/--viewer (default "
                         "1.0: real time)")
    lv.add_argument("--host", metavar="H",
                    help="address the live server listens on (default 127.0.0.1)")
    lv.add_argument("--port", type=int, metavar="P",
                    help="its TCP port (default 8765; 0: any free port)")
    lv.add_argument("--viewer", action="store_true",
                    help="also open MuJoCo's passive viewer (needs a display; paces the "
                         "run like --live)")
    return p


# -- commands -------------------------------------------------------------------------------
def _check(args, parser) -> int:
    from ._outputs import output_file_problem

    if args.json is not None:
        reason = output_file_problem(args.json)
        if reason is not None:
            msg = (f"--json: {reason}" if reason.startswith("directory ") else
                   f"--json: cannot write {args.json!r} ({reason})")
            print(f"twin check: error: {msg}", file=sys.stderr)
            raise SystemExit(2)
    if not args.no_models:
        from .sim.models import check_models

        check_models(("haptic6dof", "crs_a465"))
    from .check import main as check_main

    return check_main(seed=args.seed, json_path=args.json, models=not args.no_models)


def _run(args, parser) -> int:
    from . import scenarios

    if args.list:
        for name, sc in scenarios.SCENARIOS.items():
            print(f"{name:<16s} {sc.doc}")
        return 0
    if args.scenario is None:
        parser.error("a scenario name is required (or --list)")
    import math

    live = _live_options(args)
    fr = args.foxglove_rate
    if not (math.isfinite(fr) and 0 <= fr <= 1000):
        raise UsageError(f"--foxglove-rate: expected 0 to 1000 rows per simulated second "
                         f"(the loop's 1 kHz at most), got {fr:g}")

    if args.duration is not None and math.isfinite(args.duration) and args.duration > 0:
        check_budget("--duration", f"{args.duration:g} s simulated",
                     RUN_BASE_BYTES + RUN_BYTES_PER_S * args.duration,
                     args.duration / RUN_REAL_TIME_FACTOR)
    if live is not None and args.duration is not None and math.isfinite(args.duration) \
            and args.duration > 0:
        check_budget("--rate", f"{args.duration:g} s simulated at --rate {live.rate:g}",
                     RUN_BASE_BYTES + RUN_BYTES_PER_S * args.duration, args.duration / live.rate)
    params = scenarios.parameters(args.scenario, args.set, args.duration, args.seed)
    if args.fault:
        from .scenarios.faults import parse_fault

        params["faults"] = list(params.get("faults", [])) + [parse_fault(f) for f in args.fault]
    if args.controller or params.get("controllers"):
        _controllers(args.controller, params)
    if params.get("faults"):
        from .scenarios.faults import check_count

        check_count(params["faults"], float(params["duration"]))
    duration = float(params["duration"])
    check_budget("--duration", f"{duration:g} s simulated",
                 RUN_BASE_BYTES + RUN_BYTES_PER_S * duration, duration / RUN_REAL_TIME_FACTOR)
    if live is not None:
        check_budget("--rate", f"{duration:g} s simulated at --rate {live.rate:g}",
                     RUN_BASE_BYTES + RUN_BYTES_PER_S * duration, duration / live.rate)
    from .sim.models import check_models

    check_models(("haptic6dof", "crs_a465"))  # before the output folder exists
    from pathlib import Path

    from ._outputs import check_output_dir

    out = Path(args.out)
    created = not out.exists()
    check_output_dir(args.out, "--out")
    try:
        import shutil

        need, free = 1e6 + LOG_BYTES_PER_S * duration, shutil.disk_usage(out).free
    except OSError:
        need, free = 0.0, 1.0
    if free < need:
        _remove_empty_dir(out, created)
        raise OSError(28, f"about {_human_bytes(need)} needed for the log of {duration:g} s, "
                          f"{_human_bytes(free)} free", str(out))
    from ._jit import cache_is_warm

    if not cache_is_warm():
        print("twin run: compiling the simulation kernels (the first run after an install "
              "or a source change; about two minutes, cached for the next runs)",
              file=sys.stderr, flush=True)
    try:
        from .teleop.run import run_scenario

        summary = run_scenario(args.scenario, params, out,
                               progress=False if args.quiet else None, live=live,
                               foxglove_rate=fr, exact_log=args.exact_log)
    except BaseException as exc:
        _tidy_failed_run(out, args.scenario, created, exc)
        if isinstance(exc, OSError) and not exc.filename:
            exc.filename = str(out)  # name the output folder (a write of a file object)
        raise
    print(f"{args.scenario}: {summary['simulated_time_s']:.2f} s simulated in "
          f"{summary['wall_time_s']:.1f} s ({summary['real_time_factor']:.2f}x real time); "
          f"max loop-closure violation {summary['closure_violation_max_m']:.2e} m; "
          f"watchdog trips {summary['watchdog_trips']}; log {summary['log']}")
    pacing = summary.get("pacing")
    if pacing is not None:
        lt = pacing["lateness_ms"]
        print(f"  paced at {pacing['rate']:g}x real time: tick lateness p50 {lt['p50']:.3f} "
              f"ms, p99 {lt['p99']:.3f} ms, max {lt['max']:.3f} ms; {pacing['late_ticks']} of "
              f"{pacing['ticks']} ticks late (> {pacing['late_threshold_ms']:g} ms)")
    for f in summary.get("faults", []):
        def at(v):
            return "never" if v is None else f"{v:.3f} s"
        ch = f":{f['channel']}" if f["channel"] else ""
        print(f"  fault {f['kind']}{ch} {f['start']:g}-{f['end']:g} s: detected "
              f"{at(f['detected_at'])}, {'safe' if f['safe'] else 'NOT safe'}, recovered "
              f"{at(f['recovered_at'])}")
    return 0


def _controllers(specs: list[str], params: dict) -> None:
    """The run's controllers of the user's own (``params["controllers"]``): the scenario
    file's ``[controllers]``, then ``--controller SIDE=PKG.MOD:NAME`` (one per side);
    each checked to name something usable (UsageError, exit 2), not yet instantiated."""
    from .controllers.interface import check, parse_spec

    chosen = dict(params.get("controllers", {}))
    given: set[str] = set()
    for text in specs:
        side, target = parse_spec(text)
        if side in given:
            raise UsageError(f"--controller: {side} given twice")
        given.add(side)
        chosen[side] = target
    for side, target in chosen.items():
        check(side, target, "--controller" if side in given else "controllers")
    params["controllers"] = chosen


def _live_options(args):
    """The run's ``LiveOptions`` (None without --live and --viewer); UsageError for a bad
    or orphaned value."""
    paced = args.live or args.viewer
    if not paced:
        for flag, value in (("--rate", args.rate), ("--host", args.host),
                            ("--port", args.port)):
            if value is not None:
                raise UsageError(f"{flag}: only with --live (or --viewer)")
        return None
    if not args.live:
        for flag, value in (("--host", args.host), ("--port", args.port)):
            if value is not None:
                raise UsageError(f"{flag}: only with --live (the WebSocket server)")
    from .live.session import LiveError, LiveOptions, display_problem

    if args.viewer and display_problem():
        raise LiveError(f"--viewer: {display_problem()}")
    from .live.server import DEFAULT_HOST, DEFAULT_PORT

    if args.live and args.foxglove_rate == 0:
        raise UsageError("--foxglove-rate: 0 publishes nothing to serve with --live (give a "
                         "rate > 0, or drop --live)")
    try:
        opts = LiveOptions(rate=1.0 if args.rate is None else args.rate, serve=args.live,
                           host=DEFAULT_HOST if args.host is None else args.host,
                           port=DEFAULT_PORT if args.port is None else args.port,
                           viewer=args.viewer)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if opts.serve and opts.port:
        _check_port_free(opts.host, opts.port)
    return opts


def _check_port_free(host: str, port: int) -> None:
    """UsageError when ``host:port`` cannot be bound now (another server on it): said before
    the output folder and the kernels, not after.  A race with another process binding it in
    between still ends in the server's own one-line error (exit 1)."""
    import socket

    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT is free
            s.bind((host, port))
    except OSError as e:
        raise UsageError(f"--port: cannot listen on {host}:{port} "
                         f"({e.strerror or e}; another server may hold it)") from None


def _remove_empty_dir(out, created: bool) -> None:
    if created:
        try:
            out.rmdir()  # only if empty
        except OSError:
            pass


def _tidy_failed_run(out, name: str, created: bool, exc: BaseException) -> None:
    """After a failed or interrupted run: no 0-byte or unparsable summary, no unreadable
    log, no empty output folder we created; an interruption's summary says "interrupted"
    as its log does (run_scenario records SystemExit, the logger's SIGTERM, as "error")."""
    import json

    from ._outputs import remove_broken, write_text_atomic

    summary = out / f"{name}.summary.json"
    log = out / f"{name}.mcap"
    for p in (summary, log):
        remove_broken(p)
    if summary.is_file():
        try:
            data = json.loads(summary.read_text())
        except (OSError, ValueError):
            summary.unlink(missing_ok=True)
        else:
            if _interruption(exc) is not None and data.get("status") == "error":
                data["status"] = "interrupted"
                try:
                    write_text_atomic(summary, json.dumps(data, indent=2) + "\n")
                except OSError:
                    pass
    if log.is_file() and not isinstance(exc, (KeyboardInterrupt, SystemExit)):
        try:
            from .log import read_run

            read_run(log, topics=[])
        except Exception:  # noqa: BLE001 - unreadable: remove it (the contract)
            log.unlink(missing_ok=True)
    _remove_empty_dir(out, created)


def _dispatch(argv) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.error("a command is required: check, run, design, report or render")
    if args.command == "check":
        return _check(args, parser)
    if args.command == "run":
        return _run(args, parser)
    if args.command == "design":
        from .design.cli import run as design_run

        return design_run(args)
    if args.command in ("report", "render") and not str(args.out).strip():
        # An empty --out would be the current directory (report) or no extension (render).
        raise UsageError("--out: empty path")
    if args.command == "report":
        from .report.cli import run as report_run

        return report_run(args)
    if args.command == "sweep":
        from .sweep.cli import run as sweep_run

        return sweep_run(args)
    if args.command == "study":
        from .study.delay import run as study_run

        return study_run(args)
    if args.command == "log":
        from .log.cli import run as log_run

        return log_run(args)
    if args.command == "render":
        from .render.cli import run as render_run

        return render_run(args)
    parser.error(f"unknown command {args.command!r}")  # argparse exits with code 2
    return 2


# -- the error contract ---------------------------------------------------------------------
def _chain(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or (None if exc.__suppress_context__ else exc.__context__)


def _interruption(exc: BaseException) -> str | None:
    """"Ctrl-C" / "SIGTERM" when ``exc`` is (or was caused by) an interruption."""
    for e in _chain(exc):
        if isinstance(e, Terminated):
            return "SIGTERM"
        if isinstance(e, KeyboardInterrupt):
            return "Ctrl-C"
        if type(e).__name__ == "ArgumentError":  # ctypes re-raises one in a call as text
            if ": Terminated" in str(e):
                return "SIGTERM"
            if ": KeyboardInterrupt" in str(e):
                return "Ctrl-C"
        if isinstance(e, SystemExit) and isinstance(e.code, int) and e.code > 128:
            import signal

            try:
                return signal.Signals(e.code - 128).name
            except ValueError:
                return f"signal {e.code - 128}"
    return None


def _one_line(text: str, limit: int = 2000) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def classify(exc: BaseException) -> tuple[int, str]:
    """(exit code, one-line message) of an exception that ended a command."""
    reason = _interruption(exc)
    if reason is not None:
        code = 130 if reason == "Ctrl-C" else 128 + (15 if reason == "SIGTERM" else 0)
        if isinstance(exc, SystemExit) and isinstance(exc.code, int):
            code = exc.code
        return code, f"interrupted ({reason})"
    for e in _chain(exc):
        code = getattr(type(e), "exit_code", None)
        if code is None:
            names = {(c.__module__, c.__name__) for c in type(e).__mro__}
            code = 2 if names & _USAGE_ERRORS else 1 if names & _RUNTIME_ERRORS else None
        if code is not None:
            return int(code), _one_line(str(e) or type(e).__name__)
        if isinstance(e, OSError):
            where = f" {e.filename!r}" if e.filename else ""
            if e.filename2:
                where += f" -> {e.filename2!r}"
            what = e.strerror or str(e)
            full = " (disk full)" if e.errno in (28, 122) else ""
            if e is not exc and str(exc) and not where:  # e.g. the logger's "writing X failed"
                return 1, _one_line(f"{exc}{full}")
            return 1, _one_line(f"{what}:{where}{full}" if where else f"{what}{full}")
        if isinstance(e, MemoryError):
            return 1, "out of memory"
    msg = _one_line(f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__)
    return 1, f"internal error: {msg} (rerun with --debug for the traceback)"


def _debug_requested(argv) -> bool:
    env = os.environ.get(DEBUG_ENV, "").strip().lower()
    return env not in ("", "0", "false", "no", "off") or "--debug" in argv


def _prog(argv) -> str:
    words = [a for a in argv if not a.startswith("-")]
    if not words:
        return "twin"
    if words[0] == "design" and len(words) > 1:
        return f"twin design {words[1]}"
    return f"twin {words[0]}"


def _in_finaliser(frame) -> bool:
    """True inside a ``__del__`` or a weakref callback, where Python prints and drops an
    exception ("Exception ignored in ...") instead of propagating it."""
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _on_sigterm(signum, frame):
    import signal

    if _in_finaliser(frame):
        # Raising here would be swallowed (seen while numba disposes of LLVM objects):
        # deliver the signal again in 50 ms, outside the finaliser.
        import threading

        t = threading.Timer(0.05, os.kill, (os.getpid(), signum))
        t.daemon = True
        t.start()
        return None
    # Inside a run the logger owns Ctrl-C (it defers a signal while it queues a block):
    # hand SIGTERM to it, so it is recorded as "SIGTERM" with the same care.
    handler = signal.getsignal(signal.SIGINT)
    owner = getattr(handler, "__self__", None)
    if owner is not None and type(owner).__name__ == "RunLogger":
        return handler(signum, frame)
    raise Terminated("SIGTERM")


def main(argv: list[str] | None = None) -> int:
    """Run ``twin ARGV``; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = _debug_requested(argv)
    restore = None
    try:
        import signal
        import threading

        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL):
            restore = signal.signal(signal.SIGTERM, _on_sigterm)
        return _dispatch(argv)
    except SystemExit as exc:
        if _interruption(exc) is None:
            raise  # argparse: --help (0) and usage errors (2, one line)
        code, msg = classify(exc)
    except BaseException as exc:  # noqa: BLE001 - the contract: one line, never a traceback
        code, msg = classify(exc)
        if debug:
            import traceback

            traceback.print_exc()
    finally:
        if restore is not None:
            import signal

            signal.signal(signal.SIGTERM, restore)
    try:
        print(f"{_prog(argv)}: {msg}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
    return code


def _forget_unhandled_keyboard_interrupt() -> None:
    """CPython ends a process by SIGINT (exit -2: "killed by Ctrl-C" to a shell, the exit
    code lost) when a KeyboardInterrupt once escaped code it ran through ``PyRun_*``: that
    sets a flag, which nothing but the next such run clears.  mujoco's pybind11 callbacks
    module runs code so; a Ctrl-C handled there while numba compiles on a cold cache
    reached ``main``, which reported it (exit 130), and the process was then killed by
    SIGINT.  Running nothing through ``PyRun`` clears the flag."""
    import ctypes

    try:
        ctypes.pythonapi.PyRun_SimpleStringFlags(b"", None)
    except (AttributeError, OSError):  # not CPython, or no libpython symbols: keep the flag
        pass


def entry() -> None:
    """The ``twin`` command: :func:`main`, then exit with its code.  Once ``main`` has
    returned, every output is finished (the log, the summary, the one line), and the
    interpreter's teardown (a second or so with numba and MuJoCo loaded) would otherwise
    meet a late Ctrl-C or SIGTERM with the default action: killed by the signal, no line,
    the run's own code lost.  From here on a Ctrl-C is ignored and a SIGTERM ends the
    process at once with that code (so a teardown that hangs can still be stopped)."""
    code = main()
    import signal
    import threading

    _forget_unhandled_keyboard_interrupt()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # left in place by the finalisation
        signal.signal(signal.SIGTERM, lambda *_: os._exit(code))
    sys.exit(code)


if __name__ == "__main__":
    entry()
