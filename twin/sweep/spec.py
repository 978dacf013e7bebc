"""The sweep file: a TOML spec, validated key by key against the scenario's schema (as the
scenario files are), expanded into runs.

```toml
scenario = "free-motion"
seeds = [0, 1]                       # each point is run once per seed
metrics = ["tracking.position_rms_total_m", "wall_time_s"]   # dotted paths
keep_logs = false                    # keep each run's MCAP under DIR/runs/<id>/
objective = { metric = "tracking.position_rms_total_m", goal = "min" }   # optional
[set]                                # fixed overrides for every run
duration = 1.0
[grid]                               # every combination of these values
position_scale = [0.5, 1.0]
```

Instead of ``[grid]``: ``[random]`` or ``[lhs]`` (Latin hypercube) with ``samples``, ``seed``
and ``[random.ranges]`` / ``[lhs.ranges]``: ``key = [lo, hi]`` for a float or int key
(ints inclusive), a list of choices for a str or bool key.  A design's points are a pure
function of the spec (the sampler is seeded), so the same spec gives the same runs.

A metric path is looked up in the run summary (``twin run``'s summary JSON) and then in the
report's metrics (``twin report``'s metrics.json); ``summary.`` or ``report.`` in front
picks one.  Every error is a :class:`SpecError` (a ``ParamError``: exit code 2) naming the
file and the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from twin import scenarios
from twin.scenarios.params import Param, ParamError, ParamValue

#: Where the example sweeps live (package data).
EXAMPLES = Path(__file__).resolve().parent.parent / "scenarios" / "sweeps"
#: At most this many runs in one sweep (points x seeds): a bigger grid is refused before
#: anything is expanded (an estimate of what a table and a page stay usable at).
MAX_RUNS = 100_000
DESIGNS = ("grid", "random", "lhs")
#: Columns of the results table besides the parameters and the metrics (results.py).
RESERVED = ("seed", "status", "wall_s", "worker", "error", "run")
TOP_KEYS = {"scenario", "seeds", "metrics", "keep_logs", "objective", "set", *DESIGNS}

#: Top-level fields of a run summary (``twin.teleop.run._summary``; tests/test_sweep.py
#: checks this against a real summary) and of the report's metrics
#: (``twin.report.metrics.compute``): the first part of a metric path must be one of them.
SUMMARY_FIELDS = ("scenario", "status", "parameters", "log", "simulated_time_s", "wall_time_s",
                  "real_time_factor", "ticks", "controller_time_us", "closure_violation_max_m",
                  "watchdog_trips", "mujoco_warnings", "drive_saturated_ticks",
                  "slave_unreachable_ticks", "rejected_master_readings",
                  "master_final_speed_rad_s", "faults", "network")
REPORT_FIELDS = ("scenario", "seed", "parameters", "status", "complete", "truncated", "notice",
                 "t_start_s", "t_end_s", "closure_violation_max_m", "events", "tracking",
                 "jumps", "branch_switches", "force_feedback", "contact", "thresholds")


class SpecError(ParamError):
    """A sweep file that cannot be used: one line naming the file and the key (exit 2)."""

    exit_code = 2


@dataclass(frozen=True)
class Run:
    """One run of a sweep: a point of the design with one seed."""

    index: int                       # position in the table (point-major, then seed)
    point: dict[str, ParamValue]     # the design's keys and values (without the seed)
    seed: int
    params: dict                     # the full validated parameters of the scenario
    run_id: str                      # hash of scenario, parameters and code version


@dataclass
class Spec:
    path: Path
    scenario: str
    seeds: list[int]
    metrics: list[str]
    keep_logs: bool
    fixed: dict[str, ParamValue]
    design: str | None                         # "grid", "random", "lhs" or None
    points: list[dict[str, ParamValue]]        # the design's points, in order
    swept: list[str]                           # keys the design varies, in order
    objective: dict | None = None              # {"metric": path, "goal": "min"|"max"}
    base: dict = field(default_factory=dict)   # the scenario's parameters with ``fixed``

    @property
    def n_runs(self) -> int:
        return len(self.points) * len(self.seeds)

    @property
    def needs_report(self) -> bool:
        """Whether a metric comes from the report (the run's log is read after the run)."""
        return any(metric_source(m) == "report" for m in self.metrics)

    def runs(self, code: str) -> list[Run]:
        """Every run, point-major then seed, each with its id for code version ``code``."""
        out = []
        for point in self.points:
            for seed in self.seeds:
                params = {**self.base, **point, "seed": seed}
                out.append(Run(len(out), dict(point), seed, params,
                               run_id(self.scenario, params, code)))
        return out


def run_id(scenario: str, params: dict, code: str) -> str:
    """The hash naming a run's folder: scenario, every parameter (seed included) and the
    code version; a resumed sweep reuses a run only when all three are the same."""
    text = json.dumps({"scenario": scenario, "parameters": params, "code": code},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def metric_source(path: str) -> str:
    """"summary" or "report": where a metric path is looked up first."""
    head = path.split(".", 1)[0]
    if head == "report" or (head != "summary" and head not in SUMMARY_FIELDS):
        return "report"
    return "summary"


def _fail(where: str, msg: str) -> SpecError:
    return SpecError(f"{where}: {msg}")


def _value_list(where: str, key: str, values, param: Param) -> list[ParamValue]:
    if not isinstance(values, list) or not values:
        raise _fail(where, f"{key}: expected a non-empty list of values, got {values!r}")
    out = []
    for v in values:
        try:
            out.append(param.check(key, v))
        except ParamError as exc:
            raise _fail(where, str(exc)) from None
    if len(set(map(repr, out))) != len(out):
        raise _fail(where, f"{key}: repeated values in {values!r}")
    return out


def _range(where: str, key: str, value, param: Param):
    """A sampled key: ("num", lo, hi) for float/int, ("choice", [values]) for str/bool."""
    if param.type in (float, int):
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)):
            raise _fail(where, f"{key}: expected [lo, hi], got {value!r}")
        try:
            lo, hi = (param.check(key, v) for v in value)
        except ParamError as exc:
            raise _fail(where, str(exc)) from None
        if not lo < hi:
            raise _fail(where, f"{key}: expected lo < hi, got {value!r}")
        return ("num", lo, hi)
    return ("choice", _value_list(where, key, value, param))


def _sample(kind: str, ranges: dict, n: int, seed: int, param_types: dict) -> list[dict]:
    """n points: independent uniform draws ("random") or a Latin hypercube ("lhs": each
    key's range cut into n strata, one draw in each, strata shuffled per key)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    cols = {}
    for key, r in ranges.items():
        if kind == "lhs":
            u = (rng.permutation(n) + rng.random(n)) / n
        else:
            u = rng.random(n)
        if r[0] == "num":
            lo, hi = r[1], r[2]
            if param_types[key] is int:
                v = np.minimum(np.floor(lo + u * (hi - lo + 1)), hi).astype(int)
                cols[key] = [int(x) for x in v]
            else:
                cols[key] = [float(lo + x * (hi - lo)) for x in u]
        else:
            choices = r[1]
            idx = np.minimum((u * len(choices)).astype(int), len(choices) - 1)
            cols[key] = [choices[i] for i in idx]
    return [{k: cols[k][i] for k in ranges} for i in range(n)]


def _int(where: str, key: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise _fail(where, f"{key}: expected an integer in [{lo}, {hi}], got {value!r}")
    return value


def load_spec(path: str | Path) -> Spec:
    """Read and validate the sweep file ``path`` (a path, or the name of an example under
    ``twin/scenarios/sweeps/``, with or without ``.toml``)."""
    p = Path(path)
    if not p.exists() and not p.suffix and (EXAMPLES / f"{p.name}.toml").is_file():
        p = EXAMPLES / f"{p.name}.toml"
    elif not p.exists() and (EXAMPLES / p.name).is_file() and p.parent == Path("."):
        p = EXAMPLES / p.name
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise SpecError(f"SPEC: {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"SPEC: cannot read {str(path)!r} "
                        f"({getattr(exc, 'strerror', None) or exc})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{p.name}: {exc}") from None
    return parse_spec(raw, p)


def parse_spec(raw: dict, path: Path | str = "<spec>") -> Spec:
    """Validate the parsed TOML ``raw`` (``path`` names it in errors)."""
    path = Path(path)
    where = path.name
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise _fail(where, f"unknown key {unknown[0]!r}; valid keys: {sorted(TOP_KEYS)}")
    if "scenario" not in raw:
        raise _fail(where, "missing key 'scenario'")
    name = raw["scenario"]
    if not isinstance(name, str):
        raise _fail(where, f"scenario: expected a name, got {name!r}")
    try:
        sc = scenarios.get(name)
        base = scenarios.parameters(name)
    except ParamError as exc:
        raise _fail(where, str(exc)) from None
    schema = sc.schema

    seeds = raw.get("seeds", [base["seed"]])
    if not isinstance(seeds, list) or not seeds:
        raise _fail(where, f"seeds: expected a non-empty list of integers, got {seeds!r}")
    seeds = [_int(where, "seeds", s, 0, 2**31 - 1) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise _fail(where, f"seeds: repeated seeds in {seeds!r}")

    metrics = raw.get("metrics", [])
    if (not isinstance(metrics, list) or not metrics
            or not all(isinstance(m, str) and m.strip() for m in metrics)):
        raise _fail(where, f"metrics: expected a non-empty list of dotted paths, got {metrics!r}")
    for m in metrics:
        _check_metric(where, "metrics", m)
    if len(set(metrics)) != len(metrics):
        raise _fail(where, f"metrics: repeated paths in {metrics!r}")
    for m in metrics:
        if m in RESERVED or m in schema:
            raise _fail(where, f"metrics: {m!r} is a column of the table already; write "
                               f"'summary.{m}' or 'report.{m}'")

    keep = raw.get("keep_logs", False)
    if not isinstance(keep, bool):
        raise _fail(where, f"keep_logs: expected true or false, got {keep!r}")

    fixed = raw.get("set", {})
    if not isinstance(fixed, dict):
        raise _fail(where, f"set: expected a table of key = value, got {fixed!r}")
    for key, value in fixed.items():
        _check_key(where, "set", key, schema)
        try:
            fixed[key] = schema[key].check(key, value)
        except ParamError as exc:
            raise _fail(where, f"set.{exc}") from None

    designs = [d for d in DESIGNS if d in raw]
    if len(designs) > 1:
        raise _fail(where, f"{designs[1]}: only one design per sweep, got {designs}")
    design = designs[0] if designs else None
    points: list[dict] = [{}]
    swept: list[str] = []
    if design == "grid":
        grid = raw["grid"]
        if not isinstance(grid, dict) or not grid:
            raise _fail(where, f"grid: expected a table of key = [values], got {grid!r}")
        values = {}
        for key, vals in grid.items():
            _check_key(where, "grid", key, schema, fixed)
            values[key] = _value_list(where, f"grid.{key}", vals, schema[key])
        size = math.prod(len(v) for v in values.values()) * len(seeds)
        if size > MAX_RUNS:
            raise _fail(where, f"grid: {size} runs (points x seeds) exceed the limit of "
                               f"{MAX_RUNS}")
        swept = list(values)
        points = [dict(zip(swept, combo, strict=True))
                  for combo in itertools.product(*values.values())]
    elif design is not None:
        d = raw[design]
        if not isinstance(d, dict):
            raise _fail(where, f"{design}: expected a table, got {d!r}")
        extra = sorted(set(d) - {"samples", "seed", "ranges"})
        if extra:
            raise _fail(where, f"{design}: unknown key {extra[0]!r}; valid keys: "
                               "['ranges', 'samples', 'seed']")
        if "samples" not in d:
            raise _fail(where, f"{design}: missing key 'samples'")
        n = _int(where, f"{design}.samples", d["samples"], 1, MAX_RUNS)
        if n * len(seeds) > MAX_RUNS:
            raise _fail(where, f"{design}.samples: {n * len(seeds)} runs (points x seeds) "
                               f"exceed the limit of {MAX_RUNS}")
        seed = _int(where, f"{design}.seed", d.get("seed", 0), 0, 2**63 - 1)
        ranges = d.get("ranges")
        if not isinstance(ranges, dict) or not ranges:
            raise _fail(where, f"{design}.ranges: expected a table of key = [lo, hi] or "
                               f"[choices], got {ranges!r}")
        parsed = {}
        for key, value in ranges.items():
            _check_key(where, f"{design}.ranges", key, schema, fixed)
            parsed[key] = _range(where, f"{design}.ranges.{key}", value, schema[key])
        swept = list(parsed)
        points = _sample(design, parsed, n, seed, {k: schema[k].type for k in parsed})

    objective = raw.get("objective")
    if objective is not None:
        if (not isinstance(objective, dict) or set(objective) - {"metric", "goal"}
                or not isinstance(objective.get("metric"), str)):
            raise _fail(where, "objective: expected { metric = \"PATH\", goal = \"min\" or "
                               f"\"max\" }}, got {objective!r}")
        goal = objective.get("goal", "min")
        if goal not in ("min", "max"):
            raise _fail(where, f"objective.goal: expected \"min\" or \"max\", got {goal!r}")
        if objective["metric"] not in metrics:
            raise _fail(where, f"objective.metric: {objective['metric']!r} is not one of "
                               f"the metrics {metrics}")
        objective = {"metric": objective["metric"], "goal": goal}

    # Every point must make valid parameters (and the scenario must build them: e.g. a
    # contact table above the tool fails at build time, and is a failed run, not an error).
    full = {**base, **fixed}
    return Spec(path=path, scenario=name, seeds=seeds, metrics=list(metrics), keep_logs=keep,
                fixed=dict(fixed), design=design, points=points, swept=swept,
                objective=objective, base=full)


def _check_key(where: str, table: str, key: str, schema: dict, fixed: dict | None = None):
    if key == "seed":
        raise _fail(where, f"{table}.seed: the seeds are the top-level key 'seeds'")
    if key not in schema:
        raise _fail(where, f"{table}.{key}: unknown parameter of the scenario; valid keys: "
                           f"{sorted(k for k in schema if k != 'seed')}")
    if fixed is not None and key in fixed:
        raise _fail(where, f"{table}.{key}: also fixed in [set]")


def _check_metric(where: str, table: str, path: str) -> None:
    parts = path.split(".")
    if any(not p for p in parts):
        raise _fail(where, f"{table}: {path!r} is not a dotted path")
    if parts[0] in ("summary", "report"):
        if len(parts) == 1:
            raise _fail(where, f"{table}: {path!r} names no field")
        fields = SUMMARY_FIELDS if parts[0] == "summary" else REPORT_FIELDS
        if parts[1] not in fields:
            raise _fail(where, f"{table}: {path!r}: {parts[1]!r} is not a field of the "
                               f"run {parts[0]}; fields: {sorted(fields)}")
    elif parts[0] not in SUMMARY_FIELDS and parts[0] not in REPORT_FIELDS:
        raise _fail(where, f"{table}: {path!r}: {parts[0]!r} is not a field of the run "
                           f"summary or the report metrics; fields: "
                           f"{sorted(set(SUMMARY_FIELDS) | set(REPORT_FIELDS))}")
