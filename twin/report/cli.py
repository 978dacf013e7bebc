"""``twin report RUN.mcap [RUN2.mcap ...] --out DIR``: one page; several logs of one scenario
(free motion with smoothing none and sigmoid) are overlaid in it."""

from __future__ import annotations

import sys
from pathlib import Path

from twin._outputs import writable_dir

MCAP_MAGIC = b"\x89MCAP0\r\n"


def add_parser(subparsers):
    r = subparsers.add_parser("report", help="HTML report and metrics.json of a logged run")
    r.add_argument("run", metavar="RUN", nargs="+",
                   help="run log (.mcap) written by `twin run`; several logs of one scenario "
                        "are overlaid in one page (e.g. smoothing none and sigmoid)")
    r.add_argument("--out", required=True, metavar="DIR",
                   help="output directory for report.html and metrics.json")
    return r


#: The topics the report reads (all of them optional: a metric or plot without its topics is
#: left out, and one line names them), per scenario beyond the common ones.
TOPICS = ("/slave/pose_cmd", "/slave/pose", "/slave/pose_ref", "/slave/joint_state",
          "/closure")
SCENARIO_TOPICS = {"force-feedback": ("/master/motors", "/master/wrench_cmd"),
                   "contact": ("/slave/wrench", "/master/wrench_cmd", "/master/joint_state",
                               "/master/motors")}


def _err(msg: str, code: int = 2) -> int:
    print(f"twin report: {msg}", file=sys.stderr)
    return code


def _read(arg: str):
    """``(run, None)`` or ``(None, exit code)`` after one line on stderr."""
    path = Path(arg)
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        return None, _err(f"RUN: cannot read {arg!r} ({exc.strerror})")
    if head != MCAP_MAGIC:
        return None, _err(f"RUN: {arg!r} is not an MCAP file")
    from twin.log.reader import LogError, read_run

    try:
        run_ = read_run(path)
        run_.rows()  # decoded here: a block that does not decode is a damaged log
    except LogError as exc:  # damaged or cut before its tick channel (1), another format (2)
        return None, _err(f"RUN: {exc}", exc.exit_code)
    except OSError as exc:
        return None, _err(f"RUN: cannot read {arg!r} ({exc.strerror or exc})")
    try:
        run_.require(metadata=["scenario"], command="twin report")
    except LogError as exc:
        return None, _err(f"RUN: {exc}")
    note = run_.notice()
    if not len(run_.rows()):
        return None, _err(f"RUN: {arg}: {note or 'no tick rows'}: nothing to report on", 1)
    if note is not None:
        print(f"twin report: {note}", file=sys.stderr)
    scen = run_.metadata["scenario"].get("scenario")
    wanted = TOPICS + SCENARIO_TOPICS.get(scen, ())
    missing = [t for t in dict.fromkeys(wanted) if t not in run_.topics]
    if missing:
        print(f"twin report: the log has no {', '.join(missing)}: the metrics and plots of "
              f"{'it' if len(missing) == 1 else 'them'} are left out", file=sys.stderr)
    return run_, None


def run(args) -> int:
    """``twin report``; exit code 0, 2 bad input (a missing or non-MCAP file, a log of
    another format or without its scenario record, logs of different scenarios, an
    unwritable --out), 1 a log that cannot be read (damaged, cut before its first block).
    A truncated log is reported on what it holds, with one line on stderr saying so."""
    logs = args.run if isinstance(args.run, list) else [args.run]
    out = Path(args.out)
    for arg in logs:  # the cheap checks of every file first
        path = Path(arg)
        try:
            with path.open("rb") as f:
                head = f.read(len(MCAP_MAGIC))
        except OSError as exc:
            return _err(f"RUN: cannot read {arg!r} ({exc.strerror})")
        if head != MCAP_MAGIC:
            return _err(f"RUN: {arg!r} is not an MCAP file")
    reason = writable_dir(out)
    if reason is not None:
        return _err(f"--out: cannot write into {args.out!r} ({reason})")
    runs = []
    for arg in logs:
        run_, code = _read(arg)
        if code is not None:
            return code
        runs.append(run_)
    scens = [r.metadata["scenario"].get("scenario") for r in runs]
    if len(set(scens)) > 1:
        return _err(f"RUN: an overlay needs logs of one scenario: {logs[0]!r} is "
                    f"{scens[0]!r}, " + ", ".join(f"{a!r} is {s!r}" for a, s in
                                                 zip(logs[1:], scens[1:], strict=True)
                                                 if s != scens[0]))
    from . import build_report

    try:
        res = build_report([Path(a) for a in logs] if len(logs) > 1 else Path(logs[0]), out,
                           run=runs if len(runs) > 1 else runs[0])
    except OSError as exc:
        return _err(f"--out: cannot write into {args.out!r} ({exc.strerror or exc})", 1)
    lines = []
    for label, m in zip(res.get("labels", [""]), res.get("runs", [res]), strict=True):
        tr = m.get("tracking") or {}
        line = f"{m['scenario']}{' [' + label + ']' if label else ''}: status {m['status']}"
        if tr:
            lag = ("> 200 ms" if tr["lag_at_search_limit"] else
                   f"{tr['lag_ms']:.0f} ms" if tr["lag_ms"] is not None else None)
            line += (f", position RMS {tr['position_rms_total_m'] * 1e3:.2f} mm, orientation "
                     f"RMS {tr['orientation_rms_deg']:.2f} deg" + (f", lag {lag}" if lag else ""))
        if m.get("force_feedback"):
            from .tables import verdict

            line += f", pattern {verdict(m['force_feedback']['passed'])}"
        lines.append(line)
    print("; ".join(lines) + f"; wrote {out / 'report.html'} and {out / 'metrics.json'}")
    return 0
