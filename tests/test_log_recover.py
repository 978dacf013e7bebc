"""``twin log recover``, and ``twin report`` / ``twin render`` on truncated, damaged and
incomplete logs (issue "Reliability", items 2 and 5)."""

from __future__ import annotations

import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import NonSeekingReader, make_reader
from mcap.stream_reader import StreamReader

from twin import scenarios
from twin.log import TELEOP_LAYOUT, RunLogger, TickLayout, read_run
from twin.log.cli import main as log_main
from twin.log.golden import load_golden, rows_from_arrays
from twin.log.reader import LogError
from twin.log.recover import recover

ROOT = Path(__file__).resolve().parents[1]


def bits(a):
    return np.ascontiguousarray(a).view(np.uint64)


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    """A real run: ``twin run idle --duration 0.3``."""
    from twin.teleop.run import run_scenario

    out = tmp_path_factory.mktemp("sim")
    run_scenario("idle", scenarios.parameters("idle", duration=0.3), out, progress=False)
    return out / "idle.mcap"


@pytest.fixture(scope="module")
def whole(sim_log):
    run = read_run(sim_log)
    return run.rows(), run.events(), run.metadata


def cut_copy(src: Path, dst: Path, n: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n])
    return dst


def assert_finished_mcap(path: Path, n_rows: int) -> None:
    """``mcap``'s readers read ``path`` as a finished, indexed file with CRCs right."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        n = sum(1 for _ in reader.iter_messages())
        assert n == summary.statistics.message_count > 0
    with open(path, "rb") as f:
        assert sum(1 for _ in NonSeekingReader(f).iter_messages()) == n
    with open(path, "rb") as f:
        list(StreamReader(f, validate_crcs=True).records)
    run = read_run(path)
    assert run.complete and not run.truncated and len(run.rows()) == n_rows


def test_recover_a_cut_copy_of_a_real_run(sim_log, whole, tmp_path, capsys):
    rows, events, meta = whole
    size = sim_log.stat().st_size
    broken = cut_copy(sim_log, tmp_path / "broken.mcap", size // 2)
    before = read_run(broken)
    assert before.truncated and 0 < len(before.rows()) < len(rows)
    fixed = tmp_path / "fixed.mcap"
    assert log_main(["recover", str(broken), "--out", str(fixed)]) == 0
    out, err = capsys.readouterr()
    assert f"log ends at t = {round(before.t_end, 3):g} s of 0.3 s: truncated" in err
    assert len(err.splitlines()) == 1 and "now 'recovered'" in out
    n = len(before.rows())
    assert_finished_mcap(fixed, n)
    run = read_run(fixed)
    assert np.array_equal(bits(run.rows()), bits(rows[:n]))
    assert run.status == "recovered" and run.metadata["scenario"] == meta["scenario"]
    # the rows are twin run's, at its resolution, and the recovered log still says so
    assert run.resolution is not None and not run.resolution.lossless
    assert run.resolution.to_json() == read_run(sim_log).resolution.to_json()
    end = run.metadata["run_end"]
    assert end["t_end"] == before.t_end and end["rows"] == n and end["t_expected"] == 0.3
    assert end["original_status"] == "unfinished" and "EndOfFile" in end["reason"]
    assert run.notice() is None  # finished now; its run_end says what happened
    # its messages are the old file's, byte for byte, up to the last complete chunk
    for topic in ("/slave/pose", "/tf"):
        assert run.raw(topic) == before.raw(topic)


@settings(max_examples=12, deadline=None)
@given(frac=st.floats(0.01, 1), bit=st.one_of(st.none(), st.integers(0, 7)),
       where=st.floats(0, 1))
def test_recover_of_any_cut_or_flipped_copy(sim_log, whole, tmp_path_factory, frac, bit, where):
    """Whatever the damage: a LogError (nothing to rebuild from), or a finished file holding
    exactly the rows a salvaging read of the old one gives, a prefix of the rows written."""
    rows = whole[0]
    d = tmp_path_factory.mktemp("any")
    data = bytearray(sim_log.read_bytes()[:max(1, int(frac * sim_log.stat().st_size))])
    if bit is not None:
        data[min(int(where * len(data)), len(data) - 1)] ^= 1 << bit
    broken, fixed = d / "b.mcap", d / "f.mcap"
    broken.write_bytes(bytes(data))
    try:
        info = recover(broken, fixed)
    except LogError as e:
        assert "\n" not in str(e) and str(broken) in str(e)
        assert not fixed.exists() and not list(d.glob(".f.mcap*"))
        return
    n = info["rows"]
    if n:
        assert_finished_mcap(fixed, n)
    assert read_run(fixed).complete
    got = read_run(fixed).rows()
    assert len(got) == n and np.array_equal(bits(got), bits(rows[:n]))


def test_recover_a_writer_killed_with_sigkill(tmp_path):
    """The real thing: a process writing a log is SIGKILLed (no handler runs)."""
    path = tmp_path / "killed.mcap"
    code = f"""
import os, signal
from twin.log import RunLogger
from twin.log.golden import load_golden, rows_from_arrays
rows = rows_from_arrays(load_golden("free-motion-none"))
log = RunLogger({str(path)!r}, metadata={{"scenario": "free-motion",
                                         "parameters": {{"duration": 2.0}}}})
for k in range(9):
    log.write_block(rows[50 * k:50 * k + 50], [(float(rows[50 * k, 0]), "info", f"b{{k}}")])
os.kill(os.getpid(), signal.SIGKILL)
"""
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == -signal.SIGKILL, res.stderr
    before = read_run(path)
    assert before.truncated and before.status == "unfinished"
    n = len(before.rows())
    assert n in (400, 450)
    fixed = tmp_path / "fixed.mcap"
    info = recover(path, fixed)
    assert info["rows"] == n and info["was"] == "unfinished"
    assert_finished_mcap(fixed, n)
    run = read_run(fixed)
    assert run.events() == before.events() and len(run.events()) == n // 50
    rows = rows_from_arrays(load_golden("free-motion-none"))
    assert np.array_equal(bits(run.rows()), bits(rows[:n]))


def test_recover_a_killed_twin_run(tmp_path):
    """``twin run`` itself SIGKILLed mid-run (kernels cached by the fixtures' run; skipped if
    the run does not get to its first blocks in time)."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "run", "idle", "--duration",
                             "30", "--out", str(out), "--quiet"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = out / "idle.mcap"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and log.stat().st_size > 60_000:
                break
            time.sleep(0.05)
        else:
            pytest.skip("the run did not write its first blocks in time")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    before = read_run(log)
    assert before.truncated and before.notice().endswith("of 30 s: truncated")
    fixed = tmp_path / "fixed.mcap"
    assert log_main(["recover", str(log), "--out", str(fixed)]) == 0
    assert_finished_mcap(fixed, len(before.rows()))
    assert read_run(fixed).metadata["run_end"]["t_end"] == before.t_end


def test_recover_a_damaged_file_keeps_the_blocks_before_the_damage(sim_log, whole, tmp_path):
    rows = whole[0]
    with open(sim_log, "rb") as f:
        summary = make_reader(f).get_summary()
    ticks = next(c.id for c in summary.channels.values() if c.topic == "/ticks")
    chunks = sorted((c for c in summary.chunk_indexes if ticks in c.message_index_offsets),
                    key=lambda c: c.chunk_start_offset)  # tick blocks (not the /scene one)
    data = bytearray(sim_log.read_bytes())
    c = chunks[3]
    data[c.chunk_start_offset + c.chunk_length - 3] ^= 0x01
    broken = tmp_path / "flipped.mcap"
    broken.write_bytes(bytes(data))
    damage = f"the chunk at byte {c.chunk_start_offset} (fails its CRC|does not decompress)"
    with pytest.raises(LogError, match=damage):
        read_run(broken)
    fixed = tmp_path / "fixed.mcap"
    info = recover(broken, fixed)
    assert info["blocks"] == 3 and re.search(damage, info["reason"])
    assert_finished_mcap(fixed, info["rows"])
    assert np.array_equal(bits(read_run(fixed).rows()), bits(rows[:info["rows"]]))
    assert read_run(fixed).metadata["run_end"]["original_status"] == "unfinished"


def test_recover_a_whole_log_changes_nothing_it_holds(sim_log, whole, tmp_path, capsys):
    fixed = tmp_path / "copy.mcap"
    assert log_main(["recover", str(sim_log), "--out", str(fixed)]) == 0
    assert "nothing to recover" in capsys.readouterr().out
    run = read_run(fixed)
    assert run.status == "completed" and run.metadata == whole[2]
    assert np.array_equal(bits(run.rows()), bits(whole[0]))
    assert_finished_mcap(fixed, len(whole[0]))


@pytest.mark.parametrize("case, code, word", [
    ("missing", 2, "BROKEN: no such file"),
    ("directory", 2, "is not a file"),
    ("out_dir_missing", 2, "--out: directory"),
    ("out_is_dir", 2, "--out:"),
    ("same", 2, "is BROKEN itself"),
    ("not_mcap", 1, "not an MCAP file"),
    ("header_only", 1, "before its tick channel"),
])
def test_recover_exit_codes(case, code, word, sim_log, tmp_path, capsys):
    src, out = str(sim_log), str(tmp_path / "out.mcap")
    if case == "missing":
        src = str(tmp_path / "nope.mcap")
    elif case == "directory":
        src = str(tmp_path)
    elif case == "out_dir_missing":
        out = str(tmp_path / "no" / "such" / "x.mcap")
    elif case == "out_is_dir":
        out = str(tmp_path)
    elif case == "same":
        src = out = str(cut_copy(sim_log, tmp_path / "b.mcap", 50_000))
    elif case == "not_mcap":
        (tmp_path / "x.mcap").write_text("hello")
        src = str(tmp_path / "x.mcap")
    else:
        src = str(cut_copy(sim_log, tmp_path / "h.mcap", 30))
    assert log_main(["recover", src, "--out", out]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("twin log recover: ") and word in err
    if case != "same":
        assert not (tmp_path / "out.mcap").exists()


def test_the_log_command_wires_like_the_others(capsys):
    import argparse

    from twin.log.cli import add_parser, run

    p = argparse.ArgumentParser(prog="twin")
    sub = p.add_subparsers(dest="command")
    add_parser(sub)
    assert run(p.parse_args(["log"])) == 2
    assert "recover" in capsys.readouterr().err
    args = p.parse_args(["log", "recover", "a.mcap", "--out", "b.mcap"])
    assert args.command == "log" and args.log_command == "recover"


# ---------------------------------------------------------------------- report and render


def _report(argv):
    import argparse

    from twin.report.cli import add_parser, run

    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers(dest="command"))
    return run(p.parse_args(["report", *argv]))


def test_report_on_a_truncated_log_reports_what_is_there_and_says_so(sim_log, tmp_path,
                                                                      capsys):
    broken = cut_copy(sim_log, tmp_path / "cut.mcap", sim_log.stat().st_size * 2 // 3)
    t_end = read_run(broken).t_end
    assert _report([str(broken), "--out", str(tmp_path / "r")]) == 0
    out, err = capsys.readouterr()
    line = f"twin report: log ends at t = {round(t_end, 3):g} s of 0.3 s: truncated"
    assert err.strip() == line
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["truncated"] and m["status"] == "unfinished" and m["t_end_s"] == t_end
    assert "truncated" in (tmp_path / "r" / "report.html").read_text()
    # after recovery: a whole report, status "recovered"
    fixed = tmp_path / "fixed.mcap"
    recover(broken, fixed)
    assert _report([str(fixed), "--out", str(tmp_path / "r2")]) == 0
    assert capsys.readouterr().err == ""
    m = json.loads((tmp_path / "r2" / "metrics.json").read_text())
    assert m["status"] == "recovered" and not m["truncated"] and m["t_end_s"] == t_end


def test_report_on_a_damaged_or_empty_log_is_one_line_exit_1(sim_log, tmp_path, capsys):
    data = bytearray(sim_log.read_bytes())
    data[len(data) // 2] ^= 0x40
    (tmp_path / "flip.mcap").write_bytes(bytes(data))
    assert _report([str(tmp_path / "flip.mcap"), "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "damaged" in err and "twin log recover" in err
    cut_copy(sim_log, tmp_path / "head.mcap", 200)
    assert _report([str(tmp_path / "head.mcap"), "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "truncated" in err
    assert not (tmp_path / "r" / "metrics.json").exists()


def _subset_log(path: Path, drop: set[str]) -> None:
    """A log of the loop's rows without the topics in ``drop`` and without /events."""
    keep = [tl for tl in TELEOP_LAYOUT.topics if tl.topic not in drop]
    layout = TickLayout(tuple(keep))
    full = rows_from_arrays(load_golden("idle"))[:200]
    cols = [0] + [c for tl in keep for name, w in tl.fields
                  for c in range(TELEOP_LAYOUT.column(tl.topic, name),
                                 TELEOP_LAYOUT.column(tl.topic, name) + w)]
    rows = np.ascontiguousarray(full[:, cols])
    with RunLogger(path, {"scenario": "idle", "parameters": {"duration": 0.2}},
                   layout=layout, foxglove_rate=0) as log:
        for s in range(0, len(rows), 50):
            log.write_block(rows[s:s + 50])
    # drop the /events channel: rebuild the file without it
    from twin.log.mcapfile import McapWriter, scan

    items = []
    s = scan(path, on_metadata=lambda n, v: items.append(("m", n, v)),
             on_messages=lambda m: items.append(("c", m)))
    w = McapWriter(path.with_suffix(".tmp"), profile=s.profile, library=s.library)
    ids = {}
    for cid, ch in s.channels.items():
        if ch.topic != "/events":
            ids[cid] = w.add_channel(ch.topic, ch.message_encoding, 0, ch.metadata)
    for item in items:
        if item[0] == "m":
            w.add_metadata(item[1], item[2])
        else:
            w.write_chunk([(ids[c], t, p) for c, _, t, _, p in item[1] if c in ids])
    w.finish()
    os.replace(path.with_suffix(".tmp"), path)


def test_a_log_without_topics_the_report_reads_names_them(tmp_path, capsys):
    path = tmp_path / "subset.mcap"
    _subset_log(path, {"/slave/pose_cmd", "/closure"})
    run = read_run(path)
    assert "/events" not in run.channels and run.events() == []
    assert _report([str(path), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err.strip()
    assert err == ("twin report: the log has no /slave/pose_cmd, /closure: the metrics and "
                   "plots of them are left out")
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert "tracking" not in m and m["closure_violation_max_m"] is None


def test_a_log_without_its_scenario_record_is_bad_input(tmp_path, capsys):
    path = tmp_path / "noscen.mcap"
    with RunLogger(path) as log:  # the logger's scenario record: versions only
        log.write_block(rows_from_arrays(load_golden("idle"))[:50])
    # rename the record: a log without "scenario"
    data = path.read_bytes().replace(b"\x08\x00\x00\x00scenario", b"\x08\x00\x00\x00scenariX")
    path.write_bytes(data)
    run = read_run(path, salvage=True)
    assert "scenario" not in run.metadata
    code = _report([str(path), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    # a finished file: the renamed record fails the data section's CRC (damaged, exit 1)
    assert code == 1 and "data section fails its CRC" in err and len(err.splitlines()) == 1
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    cut = cut_copy(path, tmp_path / "cut.mcap", summary_start - 13)  # no DataEnd: no CRC
    assert _report([str(cut), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("twin report: RUN: ") and "no metadata scenario" in err
    assert len(err.splitlines()) == 1


@pytest.fixture(scope="module")
def render_cli():
    from twin.render import cli

    return cli


def test_render_on_a_truncated_log_renders_what_is_there_and_says_so(sim_log, tmp_path,
                                                                      capsys, render_cli):
    broken = cut_copy(sim_log, tmp_path / "cut.mcap", sim_log.stat().st_size // 2)
    t_end = read_run(broken).t_end
    out = tmp_path / "a.png"
    # frames are rendered in a subprocess with MUJOCO_GL=egl (as in tests/test_render.py:
    # this process may have imported mujoco with another backend)
    res = subprocess.run([sys.executable, "-m", "twin.render.cli", str(broken), "--out",
                          str(out), "--width", "64", "--height", "48", "--keyframes", "2",
                          "--no-shadows", "--quiet"], cwd=ROOT, capture_output=True, text=True,
                         env=dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT)),
                         timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stderr.strip() == (f"twin render: {broken}: log ends at t = "
                                  f"{round(t_end, 3):g} s of 0.3 s: truncated")
    assert out.is_file() and "2 frames" in res.stdout


def test_render_on_a_damaged_log_is_one_line_exit_1(sim_log, tmp_path, capsys, render_cli):
    data = bytearray(sim_log.read_bytes())
    data[len(data) // 3] ^= 0x02
    (tmp_path / "flip.mcap").write_bytes(bytes(data))
    assert render_cli.main([str(tmp_path / "flip.mcap"), "--out", str(tmp_path / "a.png"),
                            "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("twin render: RUN:") \
        and "damaged" in err
    assert not (tmp_path / "a.png").exists()


def test_render_names_the_missing_joint_states(tmp_path, capsys, render_cli):
    path = tmp_path / "subset.mcap"
    _subset_log(path, {"/master/joint_state", "/slave/joint_state"})
    assert render_cli.main([str(path), "--out", str(tmp_path / "a.png"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "/master/joint_state" in err and "/slave/joint_state" in err
