"""The runs of a sweep on Ray: one actor per worker, each a process that keeps the
simulator and the compiled kernels loaded between runs.

- Local by default: ``ray.init(num_cpus=N)`` starts a private Ray instance on this machine
  (no dashboard) and shuts it down at the end.  ``address="HOST:PORT"`` (or ``"auto"``)
  connects to a running cluster instead (``ray start --head``; docs/sweep.md); the actors
  are then spread over its nodes, and only the results travel back: a worker runs in a
  temporary folder of its own node and returns the summary, the metrics and, when logs are
  kept, the MCAP bytes, which the driver writes under ``DIR/runs/<id>/``.
- The driver keeps at most one run in flight per worker; the table's order is the spec's,
  whatever finished first, and a run's result depends only on its parameters and seed.
- A run that raises is a row with status "error" and the error's one line; a worker process
  that dies is replaced, its run an "error" row.  Ctrl-C (or SIGTERM through ``twin``)
  kills the workers, writes the table of what finished and re-raises.
- The kernels are compiled once, by the driver, before any worker starts, when numba's
  cache is cold (``twin._jit.cache_is_warm``): each worker then loads them from the cache.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import results as R
from .spec import Run, Spec

#: Ray's own start-up chatter is kept off the terminal.
_RAY_LOGGING = 40  # logging.ERROR
#: How often the driver wakes up to redraw the progress bar (s).
_TICK = 0.25


class SweepError(RuntimeError):
    """A sweep that cannot start: no Ray cluster at the address, ... (exit code 2 when the
    input names it: see ``exit_code``)."""

    exit_code = 2


def code_version() -> str:
    """A hash of the sources that make a run's results: every ``twin/**/*.py`` except this
    package, the scenario files and the models; part of each run's id, so ``--resume``
    never reuses a run of other code."""
    pkg = Path(__file__).resolve().parent.parent
    h = hashlib.sha1()
    files = [p for p in pkg.rglob("*.py") if "sweep" not in p.relative_to(pkg).parts[:1]]
    files += list(pkg.glob("scenarios/*.toml"))
    models = pkg.parent / "models"
    if models.is_dir():
        files += [p for p in models.rglob("*") if p.is_file() and p.suffix in (".xml", ".stl",
                                                                                ".obj", ".msh")]
    for p in sorted(files):
        if "__pycache__" in p.parts:
            continue
        h.update(str(p.relative_to(pkg.parent)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


#: A hook for the tests of failed runs: ``KEY=VALUE`` (comma-separated), runs with that
#: parameter value raise; ``KEY=VALUE!``: their worker process exits (a crash).
TEST_FAIL_ENV = "TWIN_SWEEP_TEST_FAIL"


def _test_failure(params: dict) -> None:
    for item in filter(None, os.environ.get(TEST_FAIL_ENV, "").split(",")):
        key, _, value = item.partition("=")
        crash = value.endswith("!")
        if key in params and str(params[key]) == value.rstrip("!"):
            if crash:
                os._exit(3)
            raise RuntimeError(f"{TEST_FAIL_ENV}: {key}={params[key]} fails (a test)")


def execute(scenario: str, params: dict, need_report: bool, keep_log: bool) -> dict:
    """One run, in the calling process: its status, error, summary, report metrics (when
    ``need_report``), MCAP bytes (when ``keep_log``), wall time and worker.  Runs in a
    temporary folder that is removed after.  A run whose log is not kept writes none: its
    rows stay in memory (``twin.teleop.RowsSink``) and the report's metrics are computed on
    them, the same as on the log (``test_metrics_in_memory_equal_the_log_s``)."""
    from twin.teleop.run import RowsSink, run_scenario

    tmp = Path(tempfile.mkdtemp(prefix="twin-sweep-"))
    t0 = time.perf_counter()
    began = time.time()  # the wall clock: comparable between the processes of a machine
    out: dict = {"status": "error", "error": None, "summary": None, "report": None,
                 "mcap": None}
    sink = None
    try:
        try:
            _test_failure(params)
            # a log that is not kept is not written: no encoding, compression or writer
            # thread to share the cores with the other workers
            sink = None if keep_log else RowsSink()
            out["summary"] = run_scenario(scenario, params, tmp, progress=False, sink=sink)
            out["status"] = out["summary"]["status"]
        except Exception as exc:  # noqa: BLE001 - the run fails, the sweep goes on
            out["error"] = _one_line(exc)
            try:
                import json

                out["summary"] = json.loads((tmp / f"{scenario}.summary.json").read_text())
            except (OSError, ValueError):
                pass
        log = tmp / f"{scenario}.mcap"
        if out["status"] == R.OK:
            if need_report:
                from twin.report import compute_metrics

                try:
                    out["report"] = compute_metrics(log if sink is None
                                                    else sink.run(out["status"]))
                except Exception as exc:  # noqa: BLE001
                    out["status"], out["error"] = "error", f"report: {_one_line(exc)}"
            if keep_log:
                out["mcap"] = log.read_bytes()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["wall_s"] = time.perf_counter() - t0
    out["span"] = (began, time.time())
    out["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return out


def warm_kernels(scenario: str, params: dict, notice=None) -> bool:
    """Compile the loop's kernels in this process if numba's cache is cold (a 10-tick run
    in a temporary folder), so that the workers load them instead of each compiling.
    Returns whether it compiled."""
    from twin._jit import cache_is_warm

    if cache_is_warm():
        return False
    if notice is not None:
        notice("compiling the simulation kernels once, before the workers start (the first "
               "run after an install or a source change; about two minutes, cached)")
    from twin.teleop.run import run_scenario

    tmp = Path(tempfile.mkdtemp(prefix="twin-sweep-warm-"))
    try:
        run_scenario(scenario, {**params, "duration": 0.01}, tmp, progress=False)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return True


class _Worker:
    """A Ray actor: one process that runs run after run (imports and kernels loaded once)."""

    def __init__(self, scenario: str, params: dict):
        t0 = time.perf_counter()
        # Load the simulator and the kernels from numba's cache with a 10-tick run.
        execute(scenario, {**params, "duration": 0.01}, False, False)
        self.start_s = time.perf_counter() - t0

    def info(self) -> dict:
        return {"worker": f"{socket.gethostname()}:{os.getpid()}", "start_s": self.start_s}

    def run(self, scenario: str, params: dict, need_report: bool, keep_log: bool) -> dict:
        return execute(scenario, params, need_report, keep_log)


@dataclass
class Outcome:
    """What a sweep did: the rows in spec order (only the runs that finished), the counts,
    and the timings (s)."""

    rows: list[dict]
    total: int
    reused: int = 0
    ran: int = 0
    failed: int = 0
    interrupted: bool = False
    workers: int = 0
    start_s: float = 0.0           # Ray up and every worker loaded
    run_s: float = 0.0             # from the first run submitted to the last one back
    wall_s: float = 0.0            # the whole sweep
    worker_start_s: list[float] = field(default_factory=list)
    #: (worker, start, end) of each run that ran, on the workers' wall clock (time.time()):
    #: which runs of different workers overlapped (not part of the table)
    spans: list[tuple[str, float, float]] = field(default_factory=list)
    missing_metrics: list[str] = field(default_factory=list)
    tables: tuple[Path, Path] | None = None


class Progress:
    """A one-line progress bar on ``stream``: runs done, rate, estimated time left."""

    def __init__(self, total: int, stream=None, enabled: bool | None = None):
        self.total, self.stream = total, stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self._last = 0.0

    def update(self, done: int, failed: int, force: bool = False) -> None:
        self.done, self.failed = done, failed
        now = time.perf_counter()
        if not self.enabled or (not force and now - self._last < 0.2):
            return
        self._last = now
        el = now - self.t0
        frac = done / self.total if self.total else 1.0
        rate = done / el if el > 0 else 0.0
        left = (self.total - done) / rate if rate > 0 else float("nan")
        eta = "--" if left != left else f"{left:.0f} s"
        bar = "#" * int(30 * frac)
        fail = f", {failed} failed" if failed else ""
        self.stream.write(f"\r  [{bar:<30s}] {done}/{self.total} runs{fail}  "
                          f"{rate * 60:.1f} runs/min  {eta} left ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.update(self.done, self.failed, force=True)
            self.stream.write("\n")
            self.stream.flush()


def _connect(address: str | None, workers: int | None):
    """(ray, workers, whether we started Ray): a private local instance with ``workers``
    CPUs on the loopback address, the cluster at ``address``, or the Ray this process has
    already started (a benchmark, a test: it is left running)."""
    import logging

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report leaves here
    import ray

    opts = dict(include_dashboard=False, logging_level=_RAY_LOGGING, log_to_driver=False,
                configure_logging=True)
    started = False
    kept = _own_signal_handlers()
    if ray.is_initialized():
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = min(workers, cpus) if workers else cpus
    elif address is None:
        n = workers or os.cpu_count() or 1
        ray.init(address="local", num_cpus=n, _node_ip_address="127.0.0.1", **opts)
        started = True
    else:
        try:
            ray.init(address=address, **opts)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise SweepError(f"--address: cannot connect to a Ray cluster at {address!r} "
                             f"({' '.join(str(exc).split())[:300]})") from None
        started = True  # connected: disconnect at the end (the cluster stays up)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = min(workers, cpus) if workers else cpus
    logging.getLogger("ray").setLevel(_RAY_LOGGING)
    _put_back(kept)
    return ray, max(1, n), started


def _own_signal_handlers() -> dict:
    """This process's SIGINT and SIGTERM handlers (main thread only, else none)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}


def _put_back(kept: dict) -> None:
    """The handlers ``ray.init`` replaced, put back: its driver's SIGTERM handler exits with
    code 15 and stays after ``ray.shutdown``, so the twin's own handling (the CLI's 143 and
    "interrupted (SIGTERM)", a log that records it) would be lost for the rest of the
    process (seen: the log's SIGTERM test, run after the sweep tests in one worker)."""
    import signal

    for sig, handler in kept.items():
        if handler is not None and signal.getsignal(sig) is not handler:
            signal.signal(sig, handler)


def run_sweep(spec: Spec, out: Path, workers: int | None = None, address: str | None = None,
              resume: bool = False, progress: Progress | None = None, notice=None,
              write: bool = True) -> Outcome:
    """Run every run of ``spec`` not reused, write ``out/runs/<id>/`` for each and the
    table of every finished run (``out/results.parquet``, ``out/results.csv``)."""
    t_all = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    code = code_version()
    runs = spec.runs(code)
    done: dict[int, dict] = {}
    failed = 0
    todo: list[Run] = []
    for run in runs:
        loaded = R.load_run(out, spec, run) if resume else None
        if R.reusable(loaded, spec):
            done[run.index] = R.make_row(spec, run, *loaded)
        else:
            todo.append(run)
    oc = Outcome(rows=[], total=len(runs), reused=len(done))
    progress = progress or Progress(len(runs), enabled=False)
    progress.update(len(done), 0, force=True)
    ray = None
    started = False
    actors: list = []
    try:
        if todo:
            from twin import scenarios

            defaults = scenarios.parameters(spec.scenario)  # valid, whatever the design
            warm_kernels(spec.scenario, defaults, notice)
            ray, n, started = _connect(address, workers)
            n = min(n, len(todo))
            oc.workers = n
            worker_cls = ray.remote(num_cpus=1, max_restarts=0)(_Worker)
            def new_actor():
                return worker_cls.remote(spec.scenario, defaults)

            actors = [new_actor() for _ in range(n)]
            infos = ray.get([a.info.remote() for a in actors])
            oc.worker_start_s = [i["start_s"] for i in infos]
            oc.start_s = time.perf_counter() - t_all
            t_run = time.perf_counter()
            free = list(actors)
            inflight: dict = {}
            queue = list(todo)
            while queue or inflight:
                while free and queue:
                    a, run = free.pop(), queue.pop(0)
                    ref = a.run.remote(spec.scenario, run.params, spec.needs_report,
                                       spec.keep_logs)
                    inflight[ref] = (a, run)
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=_TICK)
                for ref in ready:
                    a, run = inflight.pop(ref)
                    try:
                        res = ray.get(ref)
                        free.append(a)
                    except ray.exceptions.RayActorError as exc:  # the process died
                        res = {"status": "error", "error": "worker died: "
                               + " ".join(str(exc).split())[:300],
                               "wall_s": float("nan"), "worker": "?"}
                        actors.remove(a)
                        b = new_actor()
                        actors.append(b)
                        free.append(b)
                    except ray.exceptions.RayTaskError as exc:
                        res = {"status": "error", "error": _one_line(exc.cause or exc),
                               "wall_s": float("nan"), "worker": "?"}
                        free.append(a)
                    if "span" in res:
                        oc.spans.append((res["worker"], *res["span"]))
                    record = R.save_run(out, spec, run, res, code)
                    row = R.make_row(spec, run, record, *R.load_run(out, spec, run)[1:])
                    done[run.index] = row
                    oc.ran += 1
                    if row["status"] != R.OK:
                        failed += 1
                progress.update(len(done), failed)
            oc.run_s = time.perf_counter() - t_run
    except KeyboardInterrupt:
        oc.interrupted = True
        raise
    finally:
        if ray is not None:
            for a in actors:
                try:
                    ray.kill(a)
                except Exception:  # noqa: BLE001 - already gone
                    pass
            if started:
                ray.shutdown()
        progress.close()
        oc.rows = [done[i] for i in sorted(done)]
        oc.failed = sum(1 for r in oc.rows if r["status"] != R.OK)
        oc.missing_metrics = R.missing_metrics(spec, oc.rows)
        if write:
            oc.tables = R.write_tables(out, oc.rows, R.columns(spec))
        oc.wall_s = time.perf_counter() - t_all
        _LAST[0] = oc
    return oc


#: The outcome of the last sweep of this process, also when it was interrupted (the CLI
#: reports what finished).
_LAST: list[Outcome | None] = [None]
