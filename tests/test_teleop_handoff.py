"""The loop's blocks handed to the log from the compiled kernel (``TeleopLoop.run(n, log)``,
twin.log.handoff): the same log as Python's hand-overs, bit for bit; at most two blocks off
disk at any moment, held writer or killed process; a failing or closed logger stops it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from twin import scenarios
from twin.log import RunLogger, read_run
from twin.log import writer as W
from twin.log.handoff import HS_OPEN
from twin.teleop.loop import BLOCK_TICKS, RUN_TICKS, TeleopLoop
from twin.teleop.run import IDEAL_LAYOUT, RowsSink

ROOT = Path(__file__).resolve().parents[1]
TIMING = IDEAL_LAYOUT.column("/loop/timing", "controller_s")  # wall-clock time, not a result


def _loop(name: str, duration: float) -> tuple[TeleopLoop, int]:
    cfg, script, push = scenarios.get(name).build(scenarios.parameters(name,
                                                                       duration=duration))
    return TeleopLoop(cfg, script, push), round(cfg.duration / cfg.control_dt)


def _bits(rows: np.ndarray) -> np.ndarray:
    rows = rows[:, :IDEAL_LAYOUT.width].copy()
    rows[:, TIMING] = 0.0
    return rows.view(np.uint64)


def _python_rows(name: str, duration: float, ticks: int | None = None
                 ) -> tuple[np.ndarray, list]:
    """The loop a block at a time, each block handed over by Python (rows, events): its
    first ``ticks`` (all of them if None)."""
    loop, n = _loop(name, duration)
    n = n if ticks is None else ticks
    rows, events = [], []
    while sum(map(len, rows)) < n:
        rows.append(loop.run(min(BLOCK_TICKS, n - sum(map(len, rows)))).copy())
        events += loop.pop_events()
    return np.concatenate(rows), events


def _run_logged(loop: TeleopLoop, n: int, log) -> None:
    done = 0
    while done < n:
        done += len(loop.run(min(loop.run_ticks, n - done), log))


@pytest.mark.parametrize("name", ["idle", "free-motion", "force-feedback", "contact"])
def test_the_kernel_s_hand_overs_log_what_python_s_do(name, tmp_path):
    """1.33 s (two calls, a last block of 30 ticks): the log's rows bit for bit, its events
    (a block with events ends the kernel's call: Python logs it with them) and its blocks
    are those of the loop run a block at a time and handed over from Python; most blocks
    went from the kernel."""
    want, want_events = _python_rows(name, 1.33)
    loop, n = _loop(name, 1.33)
    with RunLogger(tmp_path / "k.mcap", layout=IDEAL_LAYOUT) as log:
        from_python = []
        real = log.write_block
        log.write_block = lambda rows, events=(): (from_python.append(len(rows)),
                                                   real(rows, events))
        _run_logged(loop, n, log)
        log.flush()
        blocks = log.writer_stats()["blocks"]
    run = read_run(tmp_path / "k.mcap")
    assert np.array_equal(_bits(run.rows()), _bits(want))
    assert run.events() == [(round(t * 1e9) / 1e9, lv, tx) for t, lv, tx in want_events]
    assert blocks == -(-n // BLOCK_TICKS) == 27
    # the first block has nothing in flight before it and no events: the kernel's
    assert len(from_python) < blocks
    # a sink without a kernel hand-over (the studies' RowsSink) gets the same blocks
    loop, n = _loop(name, 1.33)
    sink = RowsSink()
    _run_logged(loop, n, sink)
    assert np.array_equal(_bits(np.concatenate(sink._rows)), _bits(want))
    assert [len(r) for r in sink._rows] == [50] * 26 + [30]


def test_at_most_two_blocks_are_off_disk_while_the_kernel_hands_them_over(tmp_path,
                                                                          monkeypatch):
    """A writer that falls behind on every third block (20 ms): whenever it finishes one,
    the loop is at most two blocks past the rows on disk (what a kill would lose: the block
    in flight and the one it runs), and both the kernel and Python handed blocks over."""
    loop, n = _loop("free-motion", 1.5)
    real, seen = W._ChunkBuilder.write, []

    def slow(self, *args):
        if len(seen) % 3 == 2:
            time.sleep(0.02)
        real(self, *args)
        seen.append(loop.tick_index - sh.rows_on_disk)  # before the count of this block

    monkeypatch.setattr(W._ChunkBuilder, "write", slow)
    with RunLogger(tmp_path / "a.mcap", layout=IDEAL_LAYOUT) as log:
        sh = log._shared
        from_python = []
        real_write = log.write_block
        log.write_block = lambda rows, events=(): (from_python.append(len(rows)),
                                                   real_write(rows, events))
        _run_logged(loop, n, log)
    assert len(seen) == n // BLOCK_TICKS and max(seen) <= 2 * BLOCK_TICKS
    assert 0 < len(from_python) < len(seen)
    assert read_run(tmp_path / "a.mcap").rows().shape[0] == n


def test_a_writer_failure_stops_the_kernel_s_hand_overs_and_reaches_the_caller(tmp_path,
                                                                               monkeypatch):
    loop, n = _loop("free-motion", 3.0)
    real, calls = W._ChunkBuilder.write, []

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real(self, *args)

    monkeypatch.setattr(W._ChunkBuilder, "write", failing)
    log = RunLogger(tmp_path / "a.mcap", layout=IDEAL_LAYOUT)
    hs = log.kernel_handoff()[1]
    with pytest.raises(RuntimeError, match="No space left on device"):
        _run_logged(loop, n, log)
    assert hs[HS_OPEN] == 0.0 and len(calls) == 3  # nothing written after the failure
    assert loop.tick_index < n
    with pytest.raises(RuntimeError, match="No space left on device"):
        log.close()


def test_a_writer_thread_whose_wake_ups_fail_ends_the_run_with_its_error(tmp_path,
                                                                         monkeypatch):
    """The writer's wait on the pipe fails (the protocol broke): its failure reaches the
    caller, the kernel stops handing over, nothing hangs, and the file is finished with
    every block written before."""
    from twin.log.handoff import Handoff

    real, calls = Handoff.tags, []

    def tags(self):
        calls.append(1)
        if len(calls) == 4:
            raise OSError(9, "Bad file descriptor")
        return real(self)

    monkeypatch.setattr(Handoff, "tags", tags)
    loop, n = _loop("free-motion", 3.0)
    log = RunLogger(tmp_path / "a.mcap", layout=IDEAL_LAYOUT)
    hs = log.kernel_handoff()[1]
    with pytest.raises(RuntimeError, match="Bad file descriptor"):
        _run_logged(loop, n, log)
    assert hs[HS_OPEN] == 0.0
    with pytest.raises(RuntimeError, match="Bad file descriptor"):
        log.close()
    run = read_run(tmp_path / "a.mcap")  # one tag a read: one block in flight at most
    assert run.complete and len(run.rows()) == 3 * BLOCK_TICKS
    end = run.metadata["run_end"]
    assert run.status == end["status"] == "error" and "Bad file descriptor" in end["reason"]
    assert end["rows"] == 3 * BLOCK_TICKS


def test_ctrl_c_in_twin_run_finishes_the_log_within_two_blocks_of_the_ticks_run(tmp_path):
    """A real SIGINT while ``twin run`` runs headless (its blocks handed over from the
    kernel): exit 130, the log finished and saying interrupted, at most two blocks short
    of the ticks the summary counts."""
    import json

    out = tmp_path / "r"
    p = subprocess.Popen([sys.executable, "-m", "twin.cli", "run", "free-motion", "--duration",
                          "600", "--quiet", "--out", str(out)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120  # running: more than two calls' rows on disk
    while time.monotonic() < deadline:
        time.sleep(0.1)
        try:
            if len(read_run(out / "free-motion.mcap").rows()) > 2000:
                break
        except Exception:  # noqa: BLE001 - not there yet, or its first records not yet
            pass
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    summary = json.loads((out / "free-motion.summary.json").read_text())
    run = read_run(out / "free-motion.mcap")
    assert run.complete and run.status == summary["status"] == "interrupted"
    rows = len(run.rows())
    assert rows == run.metadata["run_end"]["rows"] and rows > 2000
    assert 0 <= summary["ticks"] - rows <= 2 * BLOCK_TICKS


def test_a_closed_logger_is_refused_before_a_tick_runs(tmp_path):
    loop, _ = _loop("idle", 1.0)
    log = RunLogger(tmp_path / "a.mcap", layout=IDEAL_LAYOUT)
    log.close()
    with pytest.raises(RuntimeError, match="closed"):
        loop.run(RUN_TICKS, log)
    assert loop.tick_index == 0


def test_run_refuses_a_number_of_ticks_it_cannot_take():
    loop, _ = _loop("idle", 1.0)
    for bad in (0, RUN_TICKS + 1, 2.5, True):
        with pytest.raises(ValueError, match=f"n: must be a whole number of ticks in "
                                             f"1..{RUN_TICKS}"):
            loop.run(bad)


@pytest.mark.parametrize("after", [0.05, 0.2])
def test_a_killed_run_loses_at_most_two_blocks_of_the_kernel_s(tmp_path, after):
    """SIGKILL while the kernel runs and hands blocks over (no handler runs): the log has
    every tick but at most two blocks of those run before the kill, bit for bit."""
    path, mark = tmp_path / "killed.mcap", tmp_path / "ticks"
    code = f"""
        import os, signal, threading, time
        from twin import scenarios
        from twin.log import RunLogger
        from twin.teleop.loop import TeleopLoop
        from twin.teleop.run import IDEAL_LAYOUT
        cfg, script, push = scenarios.get("free-motion").build(
            scenarios.parameters("free-motion", duration=60.0))
        loop = TeleopLoop(cfg, script, push)
        log = RunLogger({str(path)!r}, layout=IDEAL_LAYOUT)
        loop.run(1000, log)  # the kernels loaded

        def kill():
            while loop.tick_index <= 1000:  # the next call under way
                time.sleep(0.001)
            time.sleep({after})
            fd = os.open({str(mark)!r}, os.O_WRONLY | os.O_CREAT)
            os.write(fd, str(loop.tick_index).encode())  # run by now, at least
            os.kill(os.getpid(), signal.SIGKILL)

        threading.Thread(target=kill, daemon=True).start()
        while True:
            loop.run(1000, log)
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=tmp_path,
                            env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == -signal.SIGKILL, result.stderr
    ran = int(mark.read_text())
    rows = read_run(path).rows()
    assert ran > 1000 and len(rows) % BLOCK_TICKS == 0
    assert len(rows) >= ran - 2 * BLOCK_TICKS  # (the loop runs on while the mark is written)
    want, _ = _python_rows("free-motion", 60.0, len(rows))
    assert np.array_equal(_bits(rows), _bits(want))
