"""Scripted faults of a run: ``--fault KIND[:CHANNEL][=VALUE]@START-END`` on the command line
and a ``[[faults]]`` table in a scenario file, both checked here (no simulator, no numba).

A fault is a dict ``{kind, channel, start, end, value}``: ``channel`` a master motor A1..A7
(kinds that have one; None means all seven), ``start`` <= t < ``end`` in s of simulated
time, ``value`` the counts of an ``encoder-jump``.  ``twin.teleop.loop.TeleopLoop.inject``
runs them; docs/teleop.md ("Faults") says what each does and how it is detected.
"""

from __future__ import annotations

import math
import re
from typing import Any

from .params import ParamError

#: Every fault kind, and whether it takes a motor channel.
FAULT_KINDS: dict[str, bool] = {
    "encoder-nan": True, "encoder-stuck": True, "encoder-jump": True, "drive-fail": True,
    "ft-nan": False, "ft-dropout": False, "ft-saturate": False,
    "controller-exception": False, "deadline-miss": False, "master-tau-nan": False,
}
CHANNELS = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")
MAX_FAULTS = 8  # the loop's fault table

_TIME = r"[0-9.]+(?:[eE][-+]?[0-9]+)?"
_SPEC = re.compile(r"^(?P<kind>[a-z-]+)(?::(?P<ch>[^=@]*))?(?:=(?P<value>[^@]*))?"
                   rf"@(?P<start>{_TIME}|[^-]+)-(?P<end>.+)$")

Fault = dict[str, Any]


def check_fault(kind: Any, channel: Any, start: Any, end: Any, value: Any = None,
                where: str = "fault") -> Fault:
    """One validated fault; ParamError naming ``where`` and what is wrong."""
    if kind not in FAULT_KINDS:
        raise ParamError(f"{where}: kind {kind!r} is unknown; choose one of "
                         f"{sorted(FAULT_KINDS)}")
    if channel is not None:
        if not FAULT_KINDS[kind]:
            raise ParamError(f"{where}: {kind} has no channel (got {channel!r})")
        if channel not in CHANNELS:
            raise ParamError(f"{where}: channel {channel!r} is not a motor; choose one of "
                             f"{list(CHANNELS)}")
    for name, v in (("start", start), ("end", end)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or v < 0:
            raise ParamError(f"{where}: {name} must be a time >= 0 in s, got {v!r}")
    if not start < end:
        raise ParamError(f"{where}: start {start} must be before end {end}")
    if start == 0:  # the detectors compare with the first reading, which must be good
        raise ParamError(f"{where}: start must be after the first tick (> 0 s)")
    if kind == "encoder-jump":
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value) or value != round(value) or value == 0 \
                or abs(value) > 2**23:
            raise ParamError(f"{where}: encoder-jump needs =COUNTS, a whole number of counts "
                             f"other than 0 within the 24-bit counter, got {value!r}")
        value = int(value)
    elif value is not None:
        raise ParamError(f"{where}: {kind} takes no value (got {value!r})")
    return {"kind": kind, "channel": channel, "start": float(start), "end": float(end),
            "value": value}


def parse_fault(spec: str) -> Fault:
    """``KIND[:CHANNEL][=VALUE]@START-END`` (e.g. ``encoder-stuck:A2@0.2-0.4``,
    ``encoder-jump:A3=500@0.2-0.21``, ``ft-nan@1-1.05``)."""
    m = _SPEC.match(spec.strip())
    where = f"--fault {spec!r}"
    if m is None:
        raise ParamError(f"{where}: expected KIND[:CHANNEL][=VALUE]@START-END, e.g. "
                         f"encoder-stuck:A2@0.2-0.4")
    try:
        start, end = float(m["start"]), float(m["end"])
    except ValueError:
        raise ParamError(f"{where}: START-END must be two times in s, got "
                         f"{m['start']!r}-{m['end']!r}") from None
    value: Any = None
    if m["value"] is not None:
        try:
            value = float(m["value"])
        except ValueError:
            raise ParamError(f"{where}: VALUE must be a number, got {m['value']!r}") from None
    if m["ch"] == "":
        raise ParamError(f"{where}: CHANNEL after ':' is empty; choose one of {list(CHANNELS)}")
    return check_fault(m["kind"], m["ch"], start, end, value, where)


def faults_from_table(table: Any, source: str) -> list[Fault]:
    """The ``faults`` array of tables of a scenario file (``source`` names it)."""
    if not isinstance(table, list) or not all(isinstance(t, dict) for t in table):
        raise ParamError(f"{source}: faults must be an array of tables ([[faults]])")
    out = []
    for i, t in enumerate(table):
        where = f"{source}: faults[{i}]"
        unknown = sorted(set(t) - {"kind", "channel", "start", "end", "value"})
        if unknown:
            raise ParamError(f"{where}: unknown keys {unknown}; valid keys: "
                             f"['channel', 'end', 'kind', 'start', 'value']")
        for key in ("kind", "start", "end"):
            if key not in t:
                raise ParamError(f"{where}: missing key {key!r}")
        out.append(check_fault(t["kind"], t.get("channel"), t["start"], t["end"],
                               t.get("value"), where))
    return out


def check_count(faults: list[Fault], duration: float | None = None) -> list[Fault]:
    """At most MAX_FAULTS faults, each starting within the run's ``duration`` (s)."""
    if len(faults) > MAX_FAULTS:
        raise ParamError(f"faults: at most {MAX_FAULTS} per run, got {len(faults)}")
    for f in faults:
        if duration is not None and f["start"] >= duration:
            raise ParamError(f"fault {f['kind']}: starts at {f['start']:g} s, after the run's "
                             f"{duration:g} s")
    return faults


__all__ = ["CHANNELS", "FAULT_KINDS", "Fault", "check_fault", "faults_from_table",
           "parse_fault"]
