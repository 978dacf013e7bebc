"""Try the ``twin`` command line with bad inputs, as a new user would, and count the outcomes.

    python benchmarks/bad_inputs.py [--json FILE] [--only CLASS] [--jobs N]

Each case runs ``twin ...`` as a subprocess (a fresh interpreter, as a user's shell would)
and is scored against the contract of docs/errors.md:

- clear: the expected exit code (2 bad input, 1 runtime failure, 130 Ctrl-C, 143 SIGTERM),
  exactly one line on stderr, no traceback, and no 0-byte file or empty folder left behind;
- traceback: "Traceback" on stderr;
- other: anything else (wrong exit code, several lines, a hang past the timeout, a kill),
  printed with what happened.

Disk-full cases mount small tmpfs file systems (root only; skipped otherwise).  The mid-run
signal cases need the loop's kernels compiled (``twin run`` once); with a cold cache the
signal arrives during the compile instead, still a start-up interruption.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TWIN = [sys.executable, "-m", "twin.cli"]
TIMEOUT = 120.0
SCRATCH = Path("/nonexistent")


@dataclass
class Case:
    cls: str
    argv: list[str]
    code: int
    env: dict = field(default_factory=dict)
    signal_at: float | None = None  # seconds after start, or "mcap" (when the log appears)
    signal: int = signal.SIGINT
    wait_for: str | None = None  # a file whose appearance triggers the signal
    fill: str | None = None  # fill this file system once wait_for exists
    note: str = ""

    @property
    def label(self):
        extra = f" [{self.note}]" if self.note else ""
        return "twin " + " ".join(repr(a) if (a == "" or " " in a) else a
                                  for a in self.argv) + extra


def _mutated(tmp: Path, tag: str, name: str, mutate) -> str:
    d = tmp / f"models-{tag}"
    d.mkdir()
    for f in (ROOT / "models").glob("*.xml"):
        shutil.copy(f, d / f.name)
    p = d / f"{name}.xml"
    if mutate is None:
        p.unlink()
    else:
        p.write_text(mutate(p.read_text()))
    return str(d)


def _cut(tag):
    def f(text):
        a, b = text.index(f"<{tag}>"), text.index(f"</{tag}>") + len(tag) + 3
        return text[:a] + text[b:]
    return f


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True)
    return r.returncode == 0


def _fill(path: Path) -> None:
    try:
        with open(path / "filler", "wb") as fh:
            while True:
                fh.write(b"\0" * (1 << 20))
    except OSError:
        pass


def cases(tmp: Path) -> list[Case]:
    out = str(tmp / "out")
    c: list[Case] = []
    A = "arguments"
    for argv in (["nosuch"], [], ["run"], ["run", "nosuch"], ["run", "idle", "--set", "foo"],
                 ["run", "idle", "--set", "nosuch=1"], ["run", "idle", "--set", "=1"],
                 ["run", "idle", "--set", "release_at=abc"],
                 ["run", "idle", "--set", "release_at=nan"],
                 ["run", "idle", "--set", "release_at=1e999"],
                 ["run", "idle", "--set", "offset_x=5"], ["run", "idle", "--set", "feedback=2"],
                 ["run", "free-motion", "--set", "smoothing=cubic"],
                 ["run", "contact", "--set", "table_height=0.5"],
                 ["run", "idle", "--duration", "-1"], ["run", "idle", "--duration", "nan"],
                 ["run", "idle", "--duration", "0"], ["run", "idle", "--seed", "-1"],
                 ["run", "idle", "--seed", "1.5"], ["run", "idle", "--seed", "99999999999"],
                 ["check", "--seed", "x"], ["check", "--bogus"],
                 ["design"], ["design", "nosuch"], ["design", "optimize", "--preset", "x"],
                 ["design", "optimize", "--resolution", "abc"],
                 ["design", "optimize", "--bound", "3"],
                 ["design", "ellipses", "--lengths", "1,2,3"],
                 ["design", "ellipses", "--lengths", "0.1,-1,0.1,0.1,0.1"],
                 ["design", "ellipses", "--y", "nan"], ["design", "ellipses", "--x-max", "1"],
                 ["design", "workspace", "--margin", "1"],
                 ["design", "workspace", "--tilt", "95"],
                 ["design", "datasheet", "--tilt", "-1"], ["design", "datasheet", "--points", "1"],
                 ["report", "/no/such.mcap", "--out", out], ["report", "README.md", "--out", out],
                 ["render", "/no/such.mcap", "--out", f"{out}/x.mp4"],
                 ["render", str(ROOT / "README.md"), "--out", f"{out}/x.mp4"]):
        c.append(Case(A, argv, 2))
    P = "output paths"
    for argv in (["check", "--no-models", "--json", "/tmp"],
                 ["check", "--no-models", "--json", ""],
                 ["check", "--no-models", "--json", "/proc/check.json"],
                 ["check", "--no-models", "--json", "/no/such/dir/c.json"],
                 ["check", "--no-models", "--json", "/sys/c.json"],
                 ["run", "idle", "--out", ""], ["run", "idle", "--out", "/dev/null"],
                 ["run", "idle", "--out", "/proc/runs"], ["run", "idle", "--out", "README.md"],
                 ["run", "idle", "--out", "README.md/sub"],
                 ["design", "ellipses", "--json", "/tmp"], ["design", "ellipses", "--json", ""],
                 ["design", "ellipses", "--out", ""], ["design", "ellipses", "--out", "/dev/null"],
                 ["design", "ellipses", "--json", "/proc/e.json"],
                 ["report", str(ROOT / "renders/contact/contact.mcap"), "--out", "/dev/null"],
                 ["report", str(ROOT / "renders/contact/contact.mcap"), "--out", ""],
                 ["render", str(ROOT / "renders/contact/contact.mcap"), "--out", "/tmp"]):
        c.append(Case(P, argv, 2))
    ro = tmp / "ro"
    if _mount_tmpfs(ro, "64k") and subprocess.run(
            ["mount", "-o", "remount,ro", str(ro)], capture_output=True).returncode == 0:
        c += [Case(P, ["check", "--no-models", "--json", f"{ro}/c.json"], 2, note="read-only"),
              Case(P, ["run", "idle", "--out", f"{ro}/runs"], 2, note="read-only"),
              Case(P, ["design", "ellipses", "--out", f"{ro}/fig"], 2, note="read-only")]
    S = "sizes"
    for argv in (["design", "ellipses", "--points", "100000000"],
                 ["design", "ellipses", "--points", "99999999999999999999"],
                 ["design", "datasheet", "--points", "1000"],
                 ["design", "datasheet", "--points", "200"],
                 ["design", "optimize", "--resolution", "0.001"],
                 ["design", "optimize", "--resolution", "0.002"],
                 ["design", "optimize", "--workspace", "dexterous", "--workspace-step", "0.0005"],
                 ["design", "workspace", "--resolution", "0.0001"],
                 ["run", "idle", "--duration", "1e9"], ["run", "idle", "--duration", "5000"],
                 ["render", str(ROOT / "renders/contact/contact.mcap"), "--out", f"{out}/x.mp4",
                  "--width", "100000"],
                 ["render", str(ROOT / "renders/contact/contact.mcap"), "--out", f"{out}/x.mp4",
                  "--fps", "1e9"]):
        c.append(Case(S, argv, 2))
    M = "models"
    muts = {"truncated": ("haptic6dof", lambda t: t[: len(t) // 2]),
            "empty": ("haptic6dof", lambda t: ""), "deleted": ("haptic6dof", None),
            "no equality": ("haptic6dof", _cut("equality")),
            "no actuator": ("haptic6dof", _cut("actuator")),
            "mass=-1": ("haptic6dof", lambda t: t.replace('mass="0.06"', 'mass="-1"')),
            "mass=nan": ("haptic6dof", lambda t: t.replace('mass="0.06"', 'mass="nan"')),
            "slave sensor missing": ("crs_a465", _cut("sensor")),
            "slave damping=-1": ("crs_a465", lambda t: t.replace('damping="', 'damping="-1 ', 1)),
            "no keyframe": ("crs_a465", _cut("keyframe"))}
    for k, (name, mutate) in muts.items():
        for argv in (["check"], ["run", "idle", "--out", out]):
            c.append(Case(M, argv, 1, env={"TWIN_MODELS_DIR": _mutated(
                tmp, f"{k}-{argv[0]}".replace(" ", "_").replace("=", ""), name, mutate)},
                note=k))
    G = "signals"
    for sig, code, name in ((signal.SIGINT, 130, "Ctrl-C"), (signal.SIGTERM, 143, "SIGTERM")):
        for at in (0.02, 0.3, 1.0):
            c.append(Case(G, ["run", "idle", "--duration", "600", "--quiet", "--out",
                              f"{out}/sig-{name}-{at}"], code, signal_at=at, signal=sig,
                          note=f"{name} at {at} s"))
        c.append(Case(G, ["run", "idle", "--duration", "600", "--quiet", "--out",
                          f"{out}/sig-{name}-mid"], code, signal=sig,
                      wait_for=f"{out}/sig-{name}-mid/idle.mcap", note=f"{name} mid-run"))
        c.append(Case(G, ["design", "datasheet", "--points", "30"], code, signal_at=2.0,
                      signal=sig, note=f"{name} during design"))
    D = "disk full"
    full = tmp / "full"
    if _mount_tmpfs(full, "1m"):
        _fill(full)
        c += [Case(D, ["check", "--no-models", "--json", f"{full}/c.json"], 1, note="full"),
              Case(D, ["design", "ellipses", "--json", f"{full}/e.json"], 1, note="full"),
              Case(D, ["design", "ellipses", "--out", f"{full}/fig"], 1, note="full"),
              Case(D, ["run", "idle", "--out", f"{full}/runs"], 1, note="full")]
    filling = tmp / "filling"
    if _mount_tmpfs(filling, "16m"):
        c.append(Case(D, ["run", "idle", "--duration", "20", "--quiet", "--out",
                          f"{filling}/runs"], 1, wait_for=f"{filling}/runs/idle.mcap",
                      fill=str(filling), note="fills during the run"))
    return c


def run_case(case: Case) -> dict:
    env = dict(os.environ, **case.env)
    env.pop("TWIN_DEBUG", None)
    t0 = time.monotonic()
    p = subprocess.Popen(TWIN + case.argv, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    timer = None
    if case.signal_at is not None:
        timer = threading.Timer(case.signal_at, p.send_signal, (case.signal,))
        timer.start()
    if case.wait_for is not None:
        def watch():
            while p.poll() is None and not Path(case.wait_for).exists():
                time.sleep(0.02)
            time.sleep(0.5)
            if case.fill:
                _fill(Path(case.fill))
            elif p.poll() is None:
                p.send_signal(case.signal)
        threading.Thread(target=watch, daemon=True).start()
    try:
        _, err = p.communicate(timeout=TIMEOUT)
        hung = False
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
        hung = True
    if timer:
        timer.cancel()
    lines = [x for x in err.strip().splitlines() if not x.startswith("twin run: compiling")]
    left = []
    for a in case.argv:
        if a.startswith(str(SCRATCH)):  # only what this script's cases may have created
            q = Path(a)
            for f in ([q] if q.is_file() else q.rglob("*") if q.is_dir() else []):
                if f.is_file() and f.stat().st_size == 0:
                    left.append(str(f))
            if q.is_dir() and not any(q.iterdir()):
                left.append(str(q) + "/ (empty folder)")
    if "Traceback" in err:
        outcome = "traceback"
    elif not hung and p.returncode == case.code and len(lines) == 1 and not left:
        outcome = "clear"
    else:
        outcome = "other"
    return dict(cls=case.cls, case=case.label, expected=case.code, code=p.returncode,
                hung=hung, stderr=lines[:3] if outcome != "traceback" else lines[-1:],
                left=left, outcome=outcome, seconds=round(time.monotonic() - t0, 2))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write every outcome as JSON")
    ap.add_argument("--only", help="only the cases of this class")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    global SCRATCH
    tmp = SCRATCH = Path(tempfile.mkdtemp(prefix="twin-bad-inputs-"))
    mounts = []
    try:
        todo = [c for c in cases(tmp) if args.only in (None, c.cls)]
        mounts = [str(tmp / m) for m in ("ro", "full", "filling") if os.path.ismount(tmp / m)]
        # Signal and disk cases alone (timing); the others in parallel.
        serial = [c for c in todo if c.cls in ("signals", "disk full")]
        with cf.ThreadPoolExecutor(args.jobs) as ex:
            results = list(ex.map(run_case, [c for c in todo if c not in serial]))
        results += [run_case(c) for c in serial]
    finally:
        for m in mounts:
            subprocess.run(["umount", m], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    table: dict[str, dict[str, int]] = {}
    for r in results:
        row = table.setdefault(r["cls"], {"tried": 0, "clear": 0, "traceback": 0, "other": 0})
        row["tried"] += 1
        row[r["outcome"]] += 1
        if r["outcome"] != "clear":
            print(f"{r['outcome'].upper()}: {r['case']}: exit {r['code']} (expected "
                  f"{r['expected']}){' hung' if r['hung'] else ''}; stderr {r['stderr']}; "
                  f"left {r['left']}")
    print("\n| class | inputs tried | clear one-line errors | tracebacks | other |")
    print("|---|---:|---:|---:|---:|")
    tot = {"tried": 0, "clear": 0, "traceback": 0, "other": 0}
    for cls, row in table.items():
        print(f"| {cls} | {row['tried']} | {row['clear']} | {row['traceback']} | {row['other']} |")
        for k in tot:
            tot[k] += row[k]
    print(f"| **total** | **{tot['tried']}** | **{tot['clear']}** | **{tot['traceback']}** | "
          f"**{tot['other']}** |")
    if args.json:
        Path(args.json).write_text(json.dumps(dict(summary=table, results=results), indent=1))
    return 0 if tot["clear"] == tot["tried"] else 1


if __name__ == "__main__":
    sys.exit(main())
