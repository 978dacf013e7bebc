"""Property tests of the log reader on cut and bit-flipped files (issue "Reliability", item 6):
every read ends in the documented error (``LogError``, one line naming the file) or in the
rows, events and metadata that were written (all of them, or those of the complete blocks
before a cut), never another exception, never a hang."""

from __future__ import annotations

import contextlib
import signal
import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from twin import scenarios
from twin.log import LogFormatError, RunLogger, read_run
from twin.log.golden import load_golden, rows_from_arrays
from twin.log.mcapfile import scan
from twin.log.reader import LogError

PROPS = settings(max_examples=40, deadline=None)
LIMIT_S = 20.0  # a read of these files takes milliseconds; longer is a hang


@contextlib.contextmanager
def bounded(seconds=LIMIT_S):
    """Fail (instead of hanging the suite) if the block runs longer than ``seconds``."""
    def alarm(signum, frame):
        raise TimeoutError(f"reading took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def bits(a):
    return np.ascontiguousarray(a).view(np.uint64)


class Log:
    """A finished log and what reading it gives."""

    def __init__(self, path):
        self.path = path
        self.data = path.read_bytes()
        run = read_run(path)
        assert run.complete and not run.truncated
        self.rows = run.rows()
        self.events = run.events()
        self.metadata = run.metadata
        self.block = len(self.rows) // run.blocks
        self.t_expected = run.t_expected


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    """A real run: ``twin run idle --duration 0.3`` (the loop's 50-row blocks)."""
    from twin.teleop.run import run_scenario

    out = tmp_path_factory.mktemp("sim")
    run_scenario("idle", scenarios.parameters("idle", duration=0.3), out, progress=False)
    return Log(out / "idle.mcap")


@pytest.fixture(scope="module")
def event_log(tmp_path_factory):
    """Golden rows (no simulation) with events inside blocks and one outside."""
    path = tmp_path_factory.mktemp("ev") / "contact.mcap"
    rows = rows_from_arrays(load_golden("contact"))[:400]
    meta = {"scenario": "contact", "seed": 1, "parameters": {"duration": 2.0}}
    with RunLogger(path, meta) as log:
        for k, s in enumerate(range(0, len(rows), 50)):
            b = rows[s:s + 50]
            log.write_block(b, [(float(b[10, 0]), "warning", f"event {k}")])
            if k == 3:
                log.event(float(b[-1, 0]), "info", "outside a block")
    return Log(path)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("scratch") / "x.mcap"


def check(log: Log, path, data: bytes, *, finished_flip=False, trust_metadata=True):
    """Read ``data`` (as ``path``): the documented error, or a correct result.
    ``trust_metadata``: False for a flipped unfinished file, whose records outside chunks
    no CRC covers (rows and events are still checked)."""
    path.write_bytes(data)
    t0 = time.perf_counter()
    with bounded():
        try:
            run = read_run(path)
            rows = run.rows()
            events, notice = run.events(), run.notice()
        except LogError as e:
            msg = str(e)
            assert "\n" not in msg and str(path) in msg, msg
            assert not isinstance(e, LogFormatError) or "log format" in msg
            return "error", msg
    assert time.perf_counter() - t0 < LIMIT_S
    n = len(rows)
    assert n <= len(log.rows) and n % log.block == 0
    assert np.array_equal(bits(rows), bits(log.rows[:n])), "rows differ from those written"
    assert set(events) <= set(log.events)
    if finished_flip:  # a finished file is CRC-checked whole: only intact data gets here
        assert n == len(log.rows) and events == log.events and run.metadata == log.metadata
        assert not run.complete and run.error and "intact" in run.error
        return "intact", run.error
    if n and trust_metadata:
        assert run.metadata["scenario"] == log.metadata["scenario"]
    if run.complete:
        assert data == log.data
    if n < len(log.rows):
        assert run.truncated and not run.complete and notice is not None
        assert notice.endswith("truncated") and "\n" not in notice
        if n:
            assert f"t = {round(float(rows[-1, 0]), 3):g} s" in notice
            if log.t_expected is not None and trust_metadata:
                assert f"of {log.t_expected:g} s" in notice
    return "read", n


# ---------------------------------------------------------------------- cut files


@PROPS
@given(frac=st.floats(0, 1))
def test_a_real_run_cut_anywhere_reads_its_complete_blocks_or_says_why_not(
        sim_log, scratch, frac):
    n = int(frac * len(sim_log.data))
    kind, what = check(sim_log, scratch, sim_log.data[:n])
    if kind == "error":  # only a cut before the tick channel has nothing to read
        assert "before its tick channel" in what or "not an MCAP file" in what, what


@pytest.mark.parametrize("cut", [0, 7, 8, 9, 20, 100, -100, -37, -29, -8, -1])
def test_cuts_at_the_edges(sim_log, scratch, cut):
    kind, what = check(sim_log, scratch, sim_log.data[:cut])
    if cut < 0:  # inside the summary or footer: every row is there
        assert kind == "read" and what == len(sim_log.rows)


@PROPS
@given(frac=st.floats(0, 1))
def test_events_of_a_cut_file_are_those_of_its_blocks(event_log, scratch, frac):
    n = int(frac * len(event_log.data))
    kind, what = check(event_log, scratch, event_log.data[:n])
    if kind == "read":
        run = read_run(scratch)
        t_end = run.t_end if run.t_end is not None else -1.0
        # every event of the blocks read is there (the one outside a block goes with the next)
        want = [e for e in event_log.events if e[0] <= t_end and e[2].startswith("event")]
        assert [e for e in run.events() if e[2].startswith("event")] == want


@PROPS
@given(frac=st.floats(0.05, 1), zeros=st.integers(1, 20000))
def test_a_tail_of_zero_bytes_is_a_cut(sim_log, scratch, frac, zeros):
    """What a crash can leave: the file's size grew, its last pages were never written."""
    n = int(frac * len(sim_log.data))
    kind, what = check(sim_log, scratch, sim_log.data[:n] + bytes(zeros))
    if kind == "error":
        assert "before its tick channel" in what


# ---------------------------------------------------------------------- flipped bits


@PROPS
@given(frac=st.floats(0, 1), bit=st.integers(0, 7))
def test_a_flipped_bit_in_a_finished_log_is_found(sim_log, scratch, frac, bit):
    data = bytearray(sim_log.data)
    i = min(int(frac * len(data)), len(data) - 1)
    data[i] ^= 1 << bit
    kind, what = check(sim_log, scratch, bytes(data), finished_flip=True)
    if kind == "intact":  # only a flip after the data section leaves the data whole
        summary_start = struct.unpack_from("<Q", sim_log.data, len(sim_log.data) - 8 - 20)[0]
        assert i >= summary_start


@PROPS
@given(frac=st.floats(0, 1), bit=st.integers(0, 7), cut=st.floats(0.1, 1))
def test_a_flipped_bit_in_a_cut_log_never_gives_other_rows(event_log, scratch, frac, bit, cut):
    """An unfinished file has no CRC over its header, channels and metadata (MCAP has none
    there); its chunks are CRC-checked and its blocks counted, so the rows are never wrong."""
    data = bytearray(event_log.data[:int(cut * len(event_log.data))])
    if not data:
        return
    i = min(int(frac * len(data)), len(data) - 1)
    data[i] ^= 1 << bit
    check(event_log, scratch, bytes(data), trust_metadata=False)


@PROPS
@given(frac=st.floats(0, 1), bit=st.integers(0, 7))
def test_salvage_reads_the_intact_prefix_of_any_damaged_file(sim_log, scratch, frac, bit):
    data = bytearray(sim_log.data)
    i = min(int(frac * len(data)), len(data) - 1)
    data[i] ^= 1 << bit
    scratch.write_bytes(bytes(data))
    with bounded():
        try:
            run = read_run(scratch, salvage=True)
        except LogError as e:  # only when nothing of the tick channel is left
            assert "tick channel" in str(e) or "not an MCAP" in str(e) or "layout" in str(e) \
                or "log format" in str(e), e
            return
        rows = run.rows()
    assert np.array_equal(bits(rows), bits(sim_log.rows[:len(rows)]))
    if len(rows) < len(sim_log.rows):
        assert run.corrupt and run.notice() and "damaged" in run.notice()


# ---------------------------------------------------------------------- specific damage


def _chunks(path):
    """The chunks that hold tick blocks, in file order (a run's log starts with one that
    holds only the static /scene)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    ticks = next(c.id for c in summary.channels.values() if c.topic == "/ticks")
    return sorted((c for c in summary.chunk_indexes if ticks in c.message_index_offsets),
                  key=lambda c: c.chunk_start_offset)


def test_a_lost_block_in_the_middle_is_damage_not_a_shorter_log(sim_log, scratch):
    """A chunk cut out of the file (its record gone whole): the blocks after it would decode
    into wrong rows, so reading stops and says which block is missing."""
    chunks = _chunks(sim_log.path)
    c = chunks[2]
    start, end = c.chunk_start_offset, c.chunk_start_offset + c.chunk_length \
        + c.message_index_length
    data = sim_log.data[:start] + sim_log.data[end:]
    scratch.write_bytes(data)
    with pytest.raises(LogError, match="data section fails its CRC.*keeps the 2 tick blocks"):
        read_run(scratch)
    # cut off the finished file's end too (an unfinished file has no data CRC): the same
    scratch.write_bytes(data[:chunks[5].chunk_start_offset - (end - start)])
    with pytest.raises(LogError, match="tick block 2 is missing"):
        read_run(scratch)
    run = read_run(scratch, salvage=True)
    assert np.array_equal(bits(run.rows()), bits(sim_log.rows[:2 * sim_log.block]))
    assert "tick block 2 is missing" in run.notice()


def test_a_damaged_chunk_is_named_with_its_offset(sim_log, scratch):
    c = _chunks(sim_log.path)[1]
    data = bytearray(sim_log.data)
    data[c.chunk_start_offset + c.chunk_length - 5] ^= 0x10  # inside its compressed data
    scratch.write_bytes(bytes(data))
    with pytest.raises(LogError) as info:
        read_run(scratch)
    msg = str(info.value)
    assert f"byte {c.chunk_start_offset}" in msg and "twin log recover" in msg
    assert "keeps the 1 tick block before it" in msg


def test_the_documented_errors(sim_log, scratch, tmp_path):
    scratch.write_bytes(b"")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_run(scratch)
    scratch.write_bytes(b"x" * 100)
    with pytest.raises(LogError, match="not an MCAP file"):
        read_run(scratch)
    with pytest.raises(OSError):
        read_run(tmp_path / "missing.mcap")
    assert issubclass(LogError, ValueError)
    # read_run's format errors are LogErrors too: one class to catch
    from mcap.writer import Writer

    with open(scratch, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("scenario", {"log_format": '"1"'})
        w.finish()
    with pytest.raises(LogFormatError) as info:
        read_run(scratch)
    assert isinstance(info.value, LogError)


def test_require_names_every_missing_topic_and_record(sim_log):
    run = read_run(sim_log.path)
    run.require(topics=["/slave/pose"], metadata=["scenario", "scenario.seed"])
    with pytest.raises(LogError) as info:
        run.require(topics=["/slave/pose", "/nope", "/gone"],
                    metadata=["scenario.nokey", "run_start"], command="twin report")
    msg = str(info.value)
    assert "\n" not in msg and str(sim_log.path) in msg and "twin report" in msg
    for word in ("/nope", "/gone", "scenario.nokey", "metadata run_start"):
        assert word in msg
    assert "/slave/pose," not in msg


def test_a_whole_log_reads_as_before(sim_log):
    run = read_run(sim_log.path)
    assert run.complete and not run.truncated and run.corrupt is None and run.error is None
    assert run.notice() is None and run.t_expected == 0.3 and run.status == "completed"
    s = scan(sim_log.path)
    assert s.complete and s.data_end and s.intact <= s.size
