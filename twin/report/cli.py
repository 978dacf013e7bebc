"""``twin report RUN.mcap --out DIR``."""

from __future__ import annotations

import sys
from pathlib import Path

from twin._outputs import writable_dir

MCAP_MAGIC = b"\x89MCAP0\r\n"


def add_parser(subparsers):
    r = subparsers.add_parser("report", help="HTML report and metrics.json of a logged run")
    r.add_argument("run", metavar="RUN", help="run log (.mcap) written by `twin run`")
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


def run(args) -> int:
    """``twin report``; exit code 0, 2 bad input (a missing or non-MCAP file, a log of
    another format or without its scenario record, an unwritable --out), 1 a log that
    cannot be read (damaged, cut before its first block).  A truncated log is reported on
    what it holds, with one line on stderr saying so."""
    path = Path(args.run)
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        return _err(f"RUN: cannot read {args.run!r} ({exc.strerror})")
    if head != MCAP_MAGIC:
        return _err(f"RUN: {args.run!r} is not an MCAP file")
    out = Path(args.out)
    reason = writable_dir(out)
    if reason is not None:
        return _err(f"--out: cannot write into {args.out!r} ({reason})")
    from twin.log.reader import LogError, read_run

    from . import build_report

    try:
        run_ = read_run(path)
        run_.rows()  # decoded here: a block that does not decode is a damaged log
    except LogError as exc:  # damaged or cut before its tick channel (1), another format (2)
        return _err(f"RUN: {exc}", exc.exit_code)
    except OSError as exc:
        return _err(f"RUN: cannot read {args.run!r} ({exc.strerror or exc})")
    try:
        run_.require(metadata=["scenario"], command="twin report")
    except LogError as exc:
        return _err(f"RUN: {exc}")
    note = run_.notice()
    if not len(run_.rows()):
        return _err(f"RUN: {args.run}: {note or 'no tick rows'}: nothing to report on", 1)
    if note is not None:
        print(f"twin report: {note}", file=sys.stderr)
    scen = run_.metadata["scenario"].get("scenario")
    wanted = TOPICS + SCENARIO_TOPICS.get(scen, ())
    missing = [t for t in dict.fromkeys(wanted) if t not in run_.topics]
    if missing:
        print(f"twin report: the log has no {', '.join(missing)}: the metrics and plots of "
              f"{'it' if len(missing) == 1 else 'them'} are left out", file=sys.stderr)
    try:
        m = build_report(path, out, run=run_)
    except OSError as exc:
        return _err(f"--out: cannot write into {args.out!r} ({exc.strerror or exc})", 1)
    tr = m.get("tracking") or {}
    line = f"{m['scenario']}: status {m['status']}"
    if tr:
        line += (f", position RMS {tr['position_rms_total_m'] * 1e3:.2f} mm, orientation RMS "
                 f"{tr['orientation_rms_deg']:.2f} deg")
    if m.get("force_feedback"):
        line += f", pattern {'PASS' if m['force_feedback']['passed'] else 'FAIL'}"
    print(f"{line}; wrote {out / 'report.html'} and {out / 'metrics.json'}")
    return 0
