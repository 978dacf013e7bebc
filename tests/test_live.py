"""The live view (``twin run SCENARIO --live``, docs/teleop.md "Live view"): pacing to the
wall clock and its lateness figures, the Foxglove WebSocket server (a client on the
loopback address subscribes to /tf and counts what arrives), and the options' errors."""

from __future__ import annotations

import json
import math
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from twin import cli
from twin.live.pacing import Pacer

ROOT = Path(__file__).resolve().parents[1]
SUBPROTOCOL = "foxglove.sdk.v1"


# -- the pacer, on a fake clock --------------------------------------------------------------
class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, s):
        assert s > 0
        self.now += s


def test_pacer_sleeps_until_due_and_counts_late_ticks():
    clock = FakeClock()
    p = Pacer(2.0, 0.001, clock=clock, sleep=clock.sleep)  # twice real time: 0.5 ms a tick
    dt = 0.001
    p.wait(0.0)  # the start-up block: unpaced, 0.1 s (the kernel's first call)
    clock.now += 0.1
    p.done(np.arange(50) * dt)  # the clock starts now, at 100.1 s
    for b in range(4):
        t = 0.05 + b * 0.05 + np.arange(50) * dt
        p.wait(float(t[0]))
        # each block is due 25 ms of wall after the previous one; block 3 starts at once,
        # 15 ms late (the stall ran past its due time; no tick is skipped to catch up)
        assert clock.now == pytest.approx(100.1 + b * 0.025 + (0.015 if b == 3 else 0))
        clock.now += 0.0025 if b != 2 else 0.040  # block 2 stalls: 40 ms for 25 ms of ticks
        p.done(t)
    s = p.summary()
    assert s["rate"] == 2.0 and s["ticks"] == 200 and s["startup_ticks"] == 50
    assert s["startup_ms"] == pytest.approx(100.0)
    assert s["late_threshold_ms"] == pytest.approx(0.5)
    # a 2.5 ms block of 50 ticks: tick k done at 0.05 (k+1) ms, due at 0.5 k ms: only tick 0
    # late, by 0.05 ms (under the 0.5 ms period); block 2: tick k done at 0.8 (k+1) ms, late
    # by 0.3 k + 0.8 ms, all 50 over 0.5 ms; block 3: late by 15 + 0.05 (k+1) - 0.5 k ms,
    # over 0.5 ms for k <= 32
    assert s["late_ticks"] == 50 + 33
    assert s["lateness_ms"]["max"] == pytest.approx(0.3 * 49 + 0.8)
    assert s["lateness_ms"]["p50"] == 0.0  # 86 of 200 ticks have any lateness
    assert 0 < s["lateness_ms"]["p99"] <= s["lateness_ms"]["max"]


def test_pacer_ahead_of_time_is_not_late():
    clock = FakeClock()
    p = Pacer(1.0, 0.001, clock=clock, sleep=clock.sleep)
    for b in range(4):  # block 0: the start-up
        t = b * 0.05 + np.arange(50) * 0.001
        p.wait(float(t[0]))
        clock.now += 0.001  # 50 ticks in 1 ms: each done long before it is due
        p.done(t)
    s = p.summary()
    assert s["late_ticks"] == 0
    assert s["lateness_ms"]["p50"] == 0.0
    assert s["lateness_ms"]["max"] == pytest.approx(0.02)  # the first tick: 1/50 of 1 ms


# -- options: one line, exit 2 -----------------------------------------------------------------
def call(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("argv, culprit", [
    (["--live", "--rate", "0"], "--rate"),
    (["--live", "--rate", "-2"], "--rate"),
    (["--live", "--rate", "nan"], "--rate"),
    (["--live", "--rate", "inf"], "--rate"),
    (["--live", "--rate", "x"], "--rate"),
    (["--live", "--port", "70000"], "--port"),
    (["--live", "--port", "-1"], "--port"),
    (["--live", "--port", "80.5"], "--port"),
    (["--live", "--host", "not a host"], "--host"),
    (["--rate", "2"], "--rate"),
    (["--port", "9000"], "--port"),
    (["--viewer", "--port", "9000"], "--port"),
])
def test_bad_live_options(argv, culprit, capsys):
    code, err = call(["run", "idle", "--duration", "0.1", *argv], capsys)
    assert code == 2
    assert len(err) == 1 and culprit in err[0] and "Traceback" not in err[0], err


def test_viewer_without_display(capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, err = call(["run", "idle", "--duration", "0.1", "--viewer"], capsys)
    assert code == 2
    assert err == ["twin run: --viewer: no display (DISPLAY and WAYLAND_DISPLAY are unset)"]


@pytest.mark.skipif(not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")),
                    reason="no display here (DISPLAY and WAYLAND_DISPLAY unset): MuJoCo's "
                           "passive viewer cannot open")
def test_viewer_with_display(tmp_path):
    r = subprocess.run([sys.executable, "-m", "twin.cli", "run", "idle", "--duration", "0.3",
                        "--viewer", "--rate", "2", "--out", str(tmp_path), "--quiet"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "idle.summary.json").read_text())
    assert s["pacing"]["rate"] == 2.0 and s["pacing"]["ticks"] == 300


def test_port_in_use(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "twin.cli", "run", "idle", "--duration",
                            "0.1", "--live", "--port", str(port), "--out", str(tmp_path / "o"),
                            "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2  # an argument naming a port another server holds
    err = r.stderr.splitlines()
    assert err == [f"twin run: --port: cannot listen on 127.0.0.1:{port} (Address already "
                   f"in use; another server may hold it)"], err
    assert not (tmp_path / "o").exists()  # refused before the output folder


# -- the server: a WebSocket client subscribes to /tf -------------------------------------------
def _subscribe_tf(url: str, seconds: float):
    """Connect, subscribe to /tf; returns [(arrival wall time, log time ns)] of its messages
    and the advertised topics."""
    from websockets.sync.client import connect

    got, topics = [], {}
    # foxglove-sdk 0.30's server speaks foxglove.sdk.v1 (it refuses the older
    # foxglove.websocket.v1 name with HTTP 400); the messages are those of the protocol
    with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        end = time.monotonic() + 10
        while "/tf" not in topics and time.monotonic() < end:
            msg = ws.recv(timeout=10)
            if isinstance(msg, str):
                op = json.loads(msg)
                if op["op"] == "advertise":
                    topics.update({c["topic"]: c for c in op["channels"]})
        tf = topics["/tf"]
        assert tf["encoding"] == "protobuf" and tf["schemaName"] == "foxglove.FrameTransforms"
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7,
                                                                  "channelId": tf["id"]}]}))
        # ``seconds`` from the first message on: before it, the run may still be compiling
        # its kernels (a fresh clone's first run, up to a few minutes)
        end, first_by = None, time.monotonic() + 300
        while time.monotonic() < (end if end is not None else first_by):
            limit = end if end is not None else first_by
            try:
                msg = ws.recv(timeout=max(0.01, limit - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(msg, bytes) and msg[0] == 1:  # Message Data
                sub, t_ns = struct.unpack_from("<IQ", msg, 1)
                assert sub == 7
                got.append((time.monotonic(), t_ns))
                if end is None:
                    end = time.monotonic() + seconds
    return got, topics


def test_live_run_serves_tf_at_the_rate(tmp_path):
    pytest.importorskip("websockets", reason="the WebSocket client of this test (pip "
                                            "install websockets)")
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "run", "free-motion", "--live",
                             "--duration", "2", "--port", "0", "--out", str(tmp_path),
                             "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in proc.stderr:
            if "serving free-motion on " in line:
                url = line.split(" on ")[1].split()[0]
                break
        assert url and url.startswith("ws://127.0.0.1:"), url
        got, topics = _subscribe_tf(url, seconds=1.2)
        out, err = proc.communicate(timeout=400)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    for t in ("/scene", "/forces", "/master/motors", "/slave/pose", "/events"):
        assert t in topics
    # /tf: two messages per published row (the row's frames, the body frames), at 100 Hz
    # of simulated time; paced at rate 1.0 they arrive at 100 stamps per wall second
    stamps = sorted({t for _, t in got})
    assert len(stamps) >= 50, len(stamps)
    steps = np.diff(stamps) / 1e6
    assert np.median(steps) == pytest.approx(10.0, abs=0.01)  # ms of simulated time
    # simulated seconds per wall second between the first and the last burst received
    # (a 50 ms block's 5 stamps arrive together: count bursts, not stamps)
    first = {}
    for arrival, t in got:
        first.setdefault(t // 50_000_000, arrival)
    blocks = sorted(first)
    wall = first[blocks[-1]] - first[blocks[0]]
    sim = (blocks[-1] - blocks[0]) * 0.05
    # never faster than the wall clock (pacing); slower only if the machine starves the
    # loop (20x real time unpaced), which the lateness figures would then show
    assert 0.5 <= sim / wall <= 1.15
    s = json.loads((tmp_path / "free-motion.summary.json").read_text())
    p = s["pacing"]
    assert p["rate"] == 1.0 and p["ticks"] + p["startup_ticks"] == s["ticks"] == 2000
    assert p["startup_ticks"] == 50 and p["startup_ms"] > 0
    assert s["wall_time_s"] >= 1.95 * (1 - 0.01)  # paced after start-up: not faster
    lt = p["lateness_ms"]
    assert 0 <= lt["p50"] <= lt["p99"] <= lt["max"] and math.isfinite(lt["max"])
    assert p["late_threshold_ms"] == pytest.approx(1.0)
    assert (p["late_ticks"] == 0) == (lt["max"] <= p["late_threshold_ms"])  # consistent
    assert p["server"]["url"] == url and p["server"]["messages"] > 0
