"""twin.log (log format 2): tick blocks round trip bit for bit, Foxglove-facing topics decode
against their schemas, interrupted, killed and cut runs, format-1 files, validation."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import NonSeekingReader, make_reader
from mcap.stream_reader import StreamReader

from twin.log import (
    LOG_FORMAT,
    TELEOP_LAYOUT,
    LogFormatError,
    LogValidationError,
    RunLogger,
    TickLayout,
    TopicLayout,
    codec,
    decode_metadata_value,
    encode_metadata_value,
    fox,
    read_run,
)
from twin.log.fox import round_view
from twin.log.golden import golden_names, load_golden, rows_from_arrays

ROOT = Path(__file__).resolve().parents[1]
L = TELEOP_LAYOUT
FIXTURE_OK = [HealthCheck.function_scoped_fixture]  # tmp_path: each example rewrites its file
STATIC = [("world", "master_base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
          ("world", "slave_base", (0.9, 0.1, 0.0), (0.0, 0.0, 0.7071067811865476,
                                                   0.7071067811865476))]
TF = [("master_base", "stylus", "/master/stylus"), ("slave_base", "tool", "/slave/pose")]
PUBLISHED = ["/master/pose", "/slave/pose_cmd", "/slave/pose_ref", "/slave/pose",
             "/master/stylus", "/master/joint_state", "/slave/joint_state",
             "/master/wrench_cmd", "/slave/wrench"]


def smooth_fill(topic, field, t):
    """Stand-ins for the row topics the goldens lack: smooth full-precision values."""
    w = L.offsets[(topic, field)][1]
    return np.sin(np.outer(t, np.arange(1, w + 1)) * 1.7) * 0.01 + 0.1


def golden_rows(name: str) -> np.ndarray:
    return rows_from_arrays(load_golden(name), fill=smooth_fill)


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint64)


def odd_rows(n: int, seed: int = 0) -> np.ndarray:
    """Rows with every kind of float64: random bit patterns (NaN payloads, infinities,
    subnormals, -0.0), integral-pair columns, constant and copied columns; t = k ms."""
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, 2**64, (n, L.width), dtype=np.uint64, endpoint=False).view(float)
    rows[:, 0] = np.arange(n) * 1e-3
    special = np.array([np.nan, -np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, -2.2e-308])
    rows[rng.integers(0, n, 40), rng.integers(1, L.width, 40)] = rng.choice(special, 40)
    q, v = L.column("/slave/joint_state", "position"), L.column("/slave/joint_state", "velocity")
    rows[:, v:v + 6] = rng.standard_normal((n, 6))
    rows[0, q:q + 6] = rng.standard_normal(6)
    for k in range(1, n):  # exact Euler integrals, except a few rows
        rows[k, q:q + 6] = rows[k - 1, q:q + 6] + 0.001 * rows[k, v:v + 6]
    rows[n // 3, q + 1] += 1e-9
    c = L.column("/slave/pose_cmd", "pose.orientation")
    m = L.column("/master/pose", "pose.orientation")
    rows[:, c:c + 4] = -rows[:, m:m + 4]
    rows[:, L.column("/closure", "violation_max")] = 1.5e-7
    return rows


def write(path, rows, block=50, events=(), **kw) -> None:
    kw.setdefault("static_frames", STATIC)
    kw.setdefault("tf_frames", TF)
    with RunLogger(path, {"scenario": "test", "seed": 3}, **kw) as log:
        for s in range(0, len(rows), block):
            part = rows[s:s + block]
            log.write_block(part, [e for e in events if part[0, 0] <= e[0] <= part[-1, 0]])


def py(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


# ---------------------------------------------------------------------- layout, codec


def test_layout_round_trips_through_its_json():
    assert TickLayout.from_json(L.to_json()) == L
    assert L.width == 143 and L.column("/master/joint_state", "position") == 1
    with pytest.raises(ValueError, match="malformed"):
        TickLayout.from_dict({"topics": [{"topic": "/a"}]})


@pytest.mark.parametrize("n_rows, block", [(1, 1), (7, 3), (250, 50), (333, 100)])
def test_codec_round_trip_is_bit_identical(n_rows, block):
    rows = odd_rows(n_rows, seed=n_rows)
    enc, dec = codec.BlockEncoder(L, search_every=2), codec.BlockDecoder(L.width)
    out = [dec.decode(enc.encode(rows[s:s + block]).tobytes())
           for s in range(0, n_rows, block)]
    assert np.array_equal(bits(np.concatenate(out)), bits(rows))


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_codec_round_trip_of_random_blocks(data):
    w = data.draw(st.integers(2, 12))
    layout = TickLayout((TopicLayout("/a", "pose", (("pose.position", w - 1),)),))
    n = data.draw(st.integers(1, 40))
    words = data.draw(st.lists(st.integers(0, 2**64 - 1), min_size=n * w, max_size=n * w))
    rows = np.array(words, dtype=np.uint64).view(float).reshape(n, w)
    rows[:, 0] = np.sort(np.abs(np.nan_to_num(rows[:, 0], posinf=1.0)))
    cut = data.draw(st.integers(1, n))
    enc, dec = codec.BlockEncoder(layout, search_every=1), codec.BlockDecoder(w)
    got = np.concatenate([dec.decode(enc.encode(rows[:cut]).tobytes()),
                          *([dec.decode(enc.encode(rows[cut:]).tobytes())] if cut < n else [])])
    assert np.array_equal(bits(got), bits(rows))


def test_predictors_take_what_the_rows_offer():
    """An exact Euler integral costs no stored byte at all, a signed copy of an earlier
    column a byte plane at most, a constant nothing."""
    rows = odd_rows(100)
    rows[100 // 3, L.column("/slave/joint_state", "position") + 1] -= 1e-9  # exact again
    q = L.column("/slave/joint_state", "position")
    for k in range(1, 100):
        rows[k, q:q + 6] = rows[k - 1, q:q + 6] + 0.001 * rows[k, q + 6:q + 12]
    enc = codec.BlockEncoder(L)
    enc.encode(rows[:50])
    block = enc.encode(rows[50:]).tobytes()
    table = np.frombuffer(block, dtype=codec._COLUMN, count=L.width, offset=24)
    assert (table["mode"][q:q + 6] == codec.INTEGRAL).all()
    assert (table["planes"][q:q + 6] == 0).all()  # residuals all zero: nothing stored
    c = L.column("/slave/pose_cmd", "pose.orientation")
    assert (table["mode"][c:c + 4] == codec.COPYNEG).all()
    assert (table["ref"][c:c + 4] == L.column("/master/pose", "pose.orientation")
            + np.arange(4)).all()
    assert table["planes"][L.column("/closure", "violation_max")] == 0


def quantized_rows(n: int, seed: int = 0) -> np.ndarray:
    """odd_rows with the F/T reading quantized as the sensor's is (k * 2**-9 N, k * 2**-13
    N m, crossing zero) and the controller time as a clock difference (k * 2**-37 s, the ulp
    of CLOCK_MONOTONIC at 9-18 h of uptime)."""
    rng = np.random.default_rng(seed)
    rows = odd_rows(n, seed)
    f = L.column("/slave/wrench", "force")
    k = np.cumsum(rng.integers(-300, 301, (n, 6)), axis=0)
    rows[:, f:f + 3] = k[:, :3] * 2.0 ** -9
    rows[:, f + 3:f + 6] = k[:, 3:] * 2.0 ** -13
    rows[:, L.column("/loop/timing", "controller_s")] = rng.integers(900_000, 5_000_000, n) \
        * 2.0 ** -37
    return rows


def table_of(block) -> np.ndarray:
    return np.frombuffer(bytes(block), dtype=codec._COLUMN, count=L.width, offset=24)


def test_fixed_point_columns_cost_their_integers():
    """A quantized column is coded as the differences of its integers (FIXED, the scale in
    the reference field): |dk| <= 600 needs two byte planes, where the float64 bit patterns,
    whose exponent changes as the values cross zero, needed all eight."""
    rows = quantized_rows(200)
    enc, dec = codec.BlockEncoder(L, search_every=1), codec.BlockDecoder(L.width)
    blocks = [enc.encode(rows[s:s + 50]) for s in range(0, 200, 50)]
    f = L.column("/slave/wrench", "force")
    timing = L.column("/loop/timing", "controller_s")
    for b in blocks:
        table = table_of(b)
        assert (table["mode"][f:f + 6] == codec.FIXED).all()
        assert (table["ref"][f:f + 6] <= [9, 9, 9, 13, 13, 13]).all()  # at most the quantum
        assert (table["planes"][f:f + 6] <= 0b11).all()
        assert table["mode"][timing] == codec.FIXED and table["ref"][timing] <= 37
    got = np.concatenate([dec.decode(b.tobytes()) for b in blocks])
    assert np.array_equal(bits(got), bits(rows))


def test_a_fixed_column_that_stops_being_exact_falls_back_in_that_block():
    rows = quantized_rows(150)
    f = L.column("/slave/wrench", "force")
    rows[70, f] = 0.1  # not a multiple of any 2**-s with |k| < 2**53 beside the others
    rows[120, f + 1] = -0.0  # k = 0 is +0.0: FIXED would lose the sign
    enc, dec = codec.BlockEncoder(L, search_every=10), codec.BlockDecoder(L.width)
    blocks = [enc.encode(rows[s:s + 50]) for s in range(0, 150, 50)]
    modes = [table_of(b)["mode"][f:f + 2].tolist() for b in blocks]
    assert modes == [[codec.FIXED] * 2, [codec.DELTA, codec.FIXED], [codec.FIXED, codec.DELTA]]
    got = np.concatenate([dec.decode(b.tobytes()) for b in blocks])
    assert np.array_equal(bits(got), bits(rows))


def test_a_log_of_format_2_is_still_read(tmp_path, monkeypatch):
    """The format gate lets a file that says format 2 through (its codec-1 blocks: the
    decoder's test, test_blocks_of_codec_version_1_are_still_read)."""
    import twin.log.writer as writer

    monkeypatch.setattr(writer, "LOG_FORMAT", "2")
    rows = odd_rows(60)
    write(tmp_path / "f2.mcap", rows)
    run = read_run(tmp_path / "f2.mcap")
    assert run.metadata["scenario"]["log_format"] == "2"
    assert np.array_equal(bits(run.rows()), bits(rows))


def test_fixed_columns_as_references_and_at_their_limits():
    """FIXED columns serve as INTEGRAL and COPY references; a scale of 1023 is exact; a -0.0
    or a subnormal in the row before the block is not (DELTA then); a table that says a
    scale over 1023 is refused."""
    rows = quantized_rows(150)
    q, v = L.column("/slave/joint_state", "position"), L.column("/slave/joint_state", "velocity")
    rates = np.random.default_rng(5).integers(-300, 301, (150, 6))
    rows[:, v:v + 6] = np.cumsum(rates, axis=0) * 2.0 ** -9  # crossing zero
    for k in range(1, 150):  # exact Euler integrals of quantized rates
        rows[k, q:q + 6] = rows[k - 1, q:q + 6] + 0.001 * rows[k, v:v + 6]
    f, w = L.column("/slave/wrench", "force"), L.column("/master/wrench_cmd", "force")
    rows[:, w:w + 3] = rows[:, f:f + 3]  # the reading a copy of the (earlier) rendered force
    tiny, big = L.column("/closure", "violation_max"), L.column("/master/motors", "current")
    rows[:, tiny] = np.array([3, 5, -7, 0] * 38)[:150] * 2.0 ** -1023  # normal: >= 2**-1022
    rows[:, big + 1:big + 3] = np.cumsum(rates[:, :2], axis=0) * 2.0 ** -9
    rows[49, big + 1] = -0.0  # the row before block 2
    rows[99, big + 2] = 5e-324  # a subnormal, the row before block 3
    enc, dec = codec.BlockEncoder(L, search_every=1), codec.BlockDecoder(L.width)
    blocks = [enc.encode(rows[s:s + 50]).tobytes() for s in (0, 50, 100)]
    tables = [table_of(b) for b in blocks]
    for t in tables:
        assert (t["mode"][v:v + 6] == codec.FIXED).all()
        assert (t["mode"][q:q + 6] == codec.INTEGRAL).all()
        assert (t["ref"][q:q + 6] == v + np.arange(6)).all()
        assert (t["mode"][w:w + 3] == codec.FIXED).all()  # the earlier column
        assert (t["mode"][f:f + 3] == codec.COPY).all()
        assert (t["ref"][f:f + 3] == w + np.arange(3)).all()
        assert t["mode"][tiny] == codec.FIXED and t["ref"][tiny] == 1023
    assert [t["mode"][big + 1] == codec.FIXED for t in tables] == [False, False, True]
    assert [t["mode"][big + 2] == codec.FIXED for t in tables] == [True, False, False]
    got = np.concatenate([dec.decode(b) for b in blocks])
    assert np.array_equal(bits(got), bits(rows))
    bad = bytearray(blocks[0])
    struct.pack_into("<H", bad, 24 + 4 * tiny + 2, 1024)
    with pytest.raises(codec.CodecError, match="FIXED scale 1024 over 1023"):
        codec.BlockDecoder(L.width).decode(bytes(bad))


def test_fixed_takes_integers_below_2_53_only():
    """|k| = 2**53 - 1 (here k * 2**-9) is FIXED's largest integer: exact through the encoder
    and decoder when the mode is forced; 2**53 is refused (DELTA in its place)."""
    from twin.log import _kernels

    n, w = 4, 3
    rows = np.zeros((n, w))
    rows[:, 0] = np.arange(n) * 1e-3
    rows[:, 1] = (2.0 ** 53 - 1 - np.array([0, 7, 3, 900])) * 2.0 ** -9
    rows[:, 2] = -rows[:, 1]
    rows[2, 2] = -(2.0 ** 53) * 2.0 ** -9
    mode = np.array([codec.DELTA, codec.FIXED, codec.FIXED], dtype=np.uint8)
    out = np.empty(24 + 4 * w + 8 * w * n, dtype=np.uint8)
    end = _kernels.encode_block(np.zeros((w, codec.HISTORY)), rows, mode,
                                np.zeros(w, dtype=np.int64), float("nan"), np.zeros(w), out, 0)
    table = np.frombuffer(out[:end].tobytes(), dtype=codec._COLUMN, count=w, offset=24)
    assert table["mode"].tolist() == [codec.DELTA, codec.FIXED, codec.DELTA]
    assert table["ref"][1] == 9
    got = codec.BlockDecoder(w).decode(out[:end].tobytes())
    assert np.array_equal(bits(got), bits(rows))


def test_blocks_of_codec_version_1_are_still_read():
    """A log written before FIXED (codec 1) decodes as it did; a FIXED column in a block
    that says version 1, or after a value that is no multiple of its scale, is refused."""
    rows = odd_rows(100)  # full-precision bit patterns: FIXED applies nowhere
    enc = codec.BlockEncoder(L)
    v2 = [enc.encode(rows[s:s + 50]).tobytes() for s in (0, 50)]
    assert all(codec.FIXED not in table_of(b)["mode"] for b in v2)
    v1 = [b[:4] + struct.pack("<H", 1) + b[6:] for b in v2]
    dec = codec.BlockDecoder(L.width)
    assert np.array_equal(bits(np.concatenate([dec.decode(b) for b in v1])), bits(rows))
    fixed = codec.BlockEncoder(L).encode(quantized_rows(50)).tobytes()
    assert codec.FIXED in table_of(fixed)["mode"]
    with pytest.raises(codec.CodecError, match=f"unknown predictor mode "
                       f"{table_of(fixed)['mode'].max()} for codec version 1"):
        codec.BlockDecoder(L.width).decode(fixed[:4] + struct.pack("<H", 1) + fixed[6:])
    dec = codec.BlockDecoder(L.width)
    dec.decode(v2[0])  # the wrench's last value: a full-precision pattern
    with pytest.raises(codec.CodecError, match="FIXED .* after a value that is not"):
        dec.decode(fixed)


def product_rows(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """odd_rows whose master torques are the motors' ``kt * current`` (Table 4.2's torque
    constants, twin.hardware), the currents at full precision; and the constants."""
    from twin.hardware import MotorBank

    kt = MotorBank.master().kt
    rng = np.random.default_rng(seed)
    rows = odd_rows(n, seed)
    e, i = L.column("/master/joint_state", "effort"), L.column("/master/motors", "current")
    rows[:, i:i + 7] = rng.standard_normal((n, 7)) * [2.0, 0.5, 0.5, 2.0, 0.5, 0.5, 0.1]
    rows[:, e:e + 7] = kt * rows[:, i:i + 7]
    return rows, kt


def test_motor_torques_cost_nothing_beside_their_currents():
    """``kt * current`` is coded as PRODUCT of the current column with the constant in the
    block: no stored byte, the constant Table 4.2's bit for bit.  Currents equal across
    motors in a block (a COPY's coincidence), a zero of either sign and a torque that is no
    such product (a fault) all come back exact; a block without any current has no constant
    to find and is coded otherwise, exactly too."""
    rows, kt = product_rows(300, seed=2)
    e, i = L.column("/master/joint_state", "effort"), L.column("/master/motors", "current")
    rows[50:100, i + 3] = rows[50:100, i]  # A4's current equals A1's in block 1
    rows[50:100, e + 3] = kt[3] * rows[50:100, i + 3]
    rows[100:150, i:i + 7] = 0.0  # block 2: no current anywhere
    rows[100:150, e:e + 7] = 0.0
    rows[170, i + 1], rows[170, e + 1] = -0.0, -0.0  # kt * -0.0
    rows[260, e + 2] += 1e-3  # block 5: the torque of another current
    enc, dec = codec.BlockEncoder(L, search_every=1), codec.BlockDecoder(L.width)
    blocks = [enc.encode(rows[s:s + 50]).tobytes() for s in range(0, 300, 50)]
    for b, block in enumerate(blocks):
        t = table_of(block)
        assert (t["mode"][i:i + 7] != codec.COPY).all()  # a PRODUCT's factor stays a base
        if b == 2:
            assert (t["mode"][e:e + 7] != codec.PRODUCT).all()
            continue
        assert (t["mode"][e:e + 7] == codec.PRODUCT).all(), b
        assert (t["ref"][e:e + 7] == i + np.arange(7)).all()
        planes = t["planes"][e:e + 7]
        assert (planes[[0, 1, 3, 4, 5, 6]] == 0).all() and (planes[2] == 0) == (b != 5), b
        k = np.frombuffer(block, dtype="<f8", count=7, offset=24 + 4 * L.width)
        assert np.array_equal(bits(k), bits(kt))
    got = np.concatenate([dec.decode(b) for b in blocks])
    assert np.array_equal(bits(got), bits(rows))


SPECIAL = [np.nan, -np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, -2.2e-308, 1.7e308, 1e-300]


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_products_round_trip_whatever_the_values(data):
    """Random rows for a layout with PRODUCT pairs and a COPY candidate of the products:
    factors that are quantized (FIXED) or not, specials (NaN payloads, infinities, zeros of
    both signs, subnormals, the largest doubles) in either column, constants of any
    magnitude, products that hold on some rows only, blocks of 1 to 40 rows: every bit
    comes back."""
    w = data.draw(st.integers(1, 4))
    layout = TickLayout((
        TopicLayout("/m", "motors", (("current", w),)),
        TopicLayout("/j", "joint_state", (("effort", w),),
                    scales=(("effort", "/m", "current"),)),
        TopicLayout("/k", "joint_state", (("effort", w),)),
    ))
    n = data.draw(st.integers(1, 120))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    cur = rng.standard_normal((n, w)) * 10.0 ** rng.integers(-300, 300, w)
    if data.draw(st.booleans()):
        cur = rng.integers(-2000, 2001, (n, w)) * 2.0 ** -9  # a quantized factor: FIXED
    k = rng.standard_normal(w) * 10.0 ** rng.integers(-300, 300, w)
    with np.errstate(all="ignore"):
        eff = k * cur
    where = rng.random((n, w)) < data.draw(st.sampled_from([0.0, 0.02, 0.3]))
    eff[where] = rng.standard_normal(where.sum())
    for a in (cur, eff):
        hit = rng.random((n, w)) < 0.05
        a[hit] = rng.choice(SPECIAL, hit.sum())
    copy = np.where(rng.random((n, w)) < 0.5, eff, rng.standard_normal((n, w)))
    rows = np.column_stack([np.arange(n) * 1e-3, cur, eff, copy])
    block = data.draw(st.integers(1, 40))
    enc = codec.BlockEncoder(layout, search_every=data.draw(st.integers(1, 4)))
    dec = codec.BlockDecoder(layout.width)
    got = np.concatenate([dec.decode(enc.encode(rows[s:s + block]).tobytes())
                          for s in range(0, n, block)])
    assert np.array_equal(bits(got), bits(rows))


def test_blocks_of_codec_version_2_are_still_read():
    """A block without PRODUCT is a codec-2 block but for its version field: a log of
    format 3 decodes as it did."""
    rows = quantized_rows(100)
    enc = codec.BlockEncoder(TickLayout(tuple(  # the layout before the scales
        TopicLayout(**{**t.__dict__, "scales": ()}) for t in L.topics)))
    v3 = [enc.encode(rows[s:s + 50]).tobytes() for s in (0, 50)]
    assert all(codec.PRODUCT not in table_of(b)["mode"] for b in v3)
    assert any(codec.FIXED in table_of(b)["mode"] for b in v3)
    v2 = [b[:4] + struct.pack("<H", 2) + b[6:] for b in v3]
    dec = codec.BlockDecoder(L.width)
    assert np.array_equal(bits(np.concatenate([dec.decode(b) for b in v2])), bits(rows))


def test_the_loop_s_motor_torques_are_its_currents_times_kt():
    """In the loop's record of a contact run (the golden rows) every master torque is its
    current times the motor's kt exactly, so that once the predictors are chosen on a block
    where every motor carries current, the torques cost no stored byte."""
    rows = golden_rows("contact")
    e = L.column("/master/joint_state", "effort")
    enc = codec.BlockEncoder(L)
    tables = [table_of(enc.encode(rows[s:s + 50])) for s in range(0, len(rows), 50)]
    stored = [(t["planes"][e:e + 7] != 0).sum() for t in tables]
    assert sum(stored[4:]) == 0 and len(tables) == 40, stored  # choices at blocks 0, 4, ...


def test_decoder_refuses_products_it_cannot_resolve():
    rows, _ = product_rows(60)
    e = L.column("/master/joint_state", "effort")
    block = bytearray(codec.BlockEncoder(L).encode(rows[:50]).tobytes())
    assert table_of(block)["mode"][e] == codec.PRODUCT
    c = L.column("/slave/pose_cmd", "pose.orientation")  # a COPY column (odd_rows)
    assert table_of(block)["mode"][c] == codec.COPYNEG
    bad = bytearray(block)
    struct.pack_into("<H", bad, 24 + 4 * e + 2, c)
    with pytest.raises(codec.CodecError, match=f"column {e}: PRODUCT needs a base reference"):
        codec.BlockDecoder(L.width).decode(bytes(bad))
    with pytest.raises(codec.CodecError, match="unknown predictor mode 8 for codec version 2"):
        codec.BlockDecoder(L.width).decode(bytes(block[:4] + struct.pack("<H", 2) + block[6:]))
    with pytest.raises(codec.CodecError, match="shorter than its PRODUCT constants"):
        codec.BlockDecoder(L.width).decode(bytes(block[:24 + 4 * L.width + 8]))
    assert np.array_equal(bits(codec.BlockDecoder(L.width).decode(bytes(block))),
                          bits(rows[:50]))


def test_decoder_rejects_what_it_cannot_read():
    enc = codec.BlockEncoder(L)
    block = enc.encode(odd_rows(5)).tobytes()
    with pytest.raises(codec.CodecError, match="columns"):
        codec.BlockDecoder(L.width - 1).decode(block)
    with pytest.raises(codec.CodecError, match="magic"):
        codec.BlockDecoder(L.width).decode(b"XXXX" + block[4:])
    with pytest.raises(codec.CodecError, match="bytes"):
        codec.BlockDecoder(L.width).decode(block[:-1])


# ---------------------------------------------------------------------- round trip


@pytest.mark.parametrize("name", golden_names())
def test_golden_rows_round_trip_bit_identical_through_a_file(tmp_path, name):
    rows = golden_rows(name)
    path = tmp_path / f"{name}.mcap"
    write(path, rows, block=50)
    run = read_run(path)
    assert run.complete and run.status == "completed" and run.error is None
    assert np.array_equal(bits(run.rows()), bits(rows))
    golden = load_golden(name)
    for tl in L.topics:
        s = run.series(tl.topic)
        assert list(s) == ["t"] + [f for f, _ in tl.fields]
        assert np.array_equal(bits(s["t"]), bits(rows[:, 0]))
        for field, _ in tl.fields:
            key = f"{tl.topic}|{field}"
            if key in golden:  # the golden's own values, dtype and shape
                assert s[field].dtype == golden[key].dtype, key
                assert s[field].shape == golden[key].shape, key
                assert np.array_equal(s[field], golden[key]), key


def test_every_kind_of_double_round_trips(tmp_path):
    rows = odd_rows(301)
    write(tmp_path / "a.mcap", rows, block=100)
    run = read_run(tmp_path / "a.mcap")
    assert np.array_equal(bits(run.rows()), bits(rows))
    counts = run.series("/master/motors")["counts"]
    assert counts.dtype == np.float64  # NaN-free integers only become int64


def test_series_shapes_names_and_integer_counts(tmp_path):
    rows = golden_rows("free-motion-none")[:120]
    write(tmp_path / "a.mcap", rows)
    run = read_run(tmp_path / "a.mcap")
    s = run.series("/master/motors")
    assert s["counts"].dtype == np.int64 and s["counts"].shape == (120, 7)
    assert run.series("/closure")["violation_max"].shape == (120,)
    p = run.series("/slave/pose")
    assert p["pose.position"].shape == (120, 3) and p["pose.orientation"].shape == (120, 4)
    assert run.topics == [tl.topic for tl in L.topics] + ["/tf", "/events"]
    assert run.counts["/slave/pose"] == 120 and run.t_end == rows[-1, 0]
    with pytest.raises(KeyError, match="no topic"):
        run.series("/nope")


def test_the_caller_may_reuse_its_buffer_at_once(tmp_path):
    rows = golden_rows("idle")[:200]
    buf = np.empty((50, L.width))
    with RunLogger(tmp_path / "a.mcap") as log:
        for s in range(0, 200, 50):
            buf[:] = rows[s:s + 50]
            log.write_block(buf)
            buf[:] = np.nan  # the loop overwrites its block right away
    assert np.array_equal(bits(read_run(tmp_path / "a.mcap").rows()), bits(rows))


def test_tf_series_static_and_dynamic_frames_at_the_tf_rate(tmp_path):
    rows = golden_rows("free-motion-none")[:100]
    write(tmp_path / "a.mcap", rows)
    run = read_run(tmp_path / "a.mcap")
    assert run.published().tolist() == list(range(0, 100, 10))  # 100 Hz of 1 kHz rows
    tf = run.tf_series("world", "slave_base")
    assert tf["translation"].shape == (10, 3) and tf["t"].tolist() == rows[::10, 0].tolist()
    assert (tf["translation"] == [0.9, 0.1, 0.0]).all()
    tool = run.tf_series("slave_base", "tool")
    c = L.column("/slave/pose", "pose.position")
    assert np.array_equal(tool["translation"], rows[::10, c:c + 3])
    assert np.array_equal(tool["rotation"], rows[::10, c + 3:c + 7])
    # what is on /tf in the file (decoded in test_foxglove_topics_...) is the same rows
    assert [t for t, _ in run.raw("/tf")] == [round(t * 1e9) for t in tf["t"]]
    with pytest.raises(KeyError, match="known"):
        run.tf_series("world", "moon")
    write(tmp_path / "b.mcap", rows, foxglove_rate=0)
    with pytest.raises(KeyError, match="no /tf"):
        read_run(tmp_path / "b.mcap").tf_series("slave_base", "tool")


def test_events_in_blocks_and_outside_and_their_order(tmp_path):
    rows = golden_rows("idle")[:150]
    path = tmp_path / "a.mcap"
    with RunLogger(path) as log:
        log.event(0.0, "info", "start")
        log.write_block(rows[:100], [(0.05, "warning", "watchdog: stale"),
                                     (0.01, "debug", "é ünïcode")])
        log.event(0.12, "error", "held")
        log.write_block(rows[100:])
    ev = read_run(path).events()
    assert ev == [(0.0, "info", "start"), (0.01, "debug", "é ünïcode"),
                  (0.05, "warning", "watchdog: stale"), (0.12, "error", "held")]


def test_metadata_round_trip(tmp_path):
    meta = {"scenario": "free-motion", "seed": 7, "parameters": {"gain": [1.0, 2.5]},
            "note": "42", "limit": float("inf")}
    path = tmp_path / "a.mcap"
    with RunLogger(path, meta) as log:
        log.add_metadata("calibration", {"offset": 0.25})
    run = read_run(path)
    sc = run.metadata["scenario"]
    assert sc["seed"] == 7 and sc["parameters"] == {"gain": [1.0, 2.5]} and sc["note"] == "42"
    assert sc["limit"] == float("inf") and sc["log_format"] == LOG_FORMAT
    assert "mujoco_version" in sc and "foxglove_sdk_version" in sc
    assert run.metadata["calibration"] == {"offset": 0.25}
    assert run.metadata["run_end"] == {"status": "completed", "reason": "", "t_end": 0.0,
                                       "rows": 0}
    assert run.layout == L and run.rows().shape == (0, L.width)


@pytest.mark.parametrize("value", ["free", "42", "true", 1.5, None, [1, "a"], {"k": [2]}])
def test_metadata_value_codec_is_exact(value):
    assert decode_metadata_value(encode_metadata_value(value)) == value


def test_same_rows_same_bytes(tmp_path):
    rows = golden_rows("contact")[:300]
    write(tmp_path / "a.mcap", rows)
    write(tmp_path / "b.mcap", rows)
    a, b = (tmp_path / "a.mcap").read_bytes(), (tmp_path / "b.mcap").read_bytes()
    # the scenario record holds no time stamp, so two logs of the same rows are one file
    assert a == b


# ---------------------------------------------------------------------- Foxglove topics


def _classes(run, topic):
    """google.protobuf message class of a channel, from the FileDescriptorSet in the file."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    from twin.log.mcapfile import scan

    s = scan(run.path)
    ch = next(c for c in s.channels.values() if c.topic == topic)
    sid = next(i for i, (name, _, _) in s.schemas.items() if name == ch.schema_name)
    name, encoding, data = s.schemas[sid]
    assert encoding == "protobuf" and ch.message_encoding == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def test_foxglove_topics_decode_against_their_schemas_and_match_the_rows(tmp_path):
    rows = golden_rows("force-feedback")[:300]
    write(tmp_path / "a.mcap", rows, block=100, events=[(0.1, "warning", "push")])
    run = read_run(tmp_path / "a.mcap")
    assert run.channels["/tf"] == "foxglove.FrameTransforms"
    assert run.channels["/events"] == "foxglove.Log"
    assert run.channels["/slave/pose"] == "foxglove.PoseInFrame"
    assert run.channels["/slave/joint_state"] == "foxglove.JointStates"
    assert run.channels["/slave/wrench"] == "twin.Wrench"
    assert set(run.channels) == {"/ticks", "/events", "/tf", *PUBLISHED}
    t_ns = [round(t * 1e9) for t in rows[::10, 0]]  # 100 Hz: the first row of every 10 ms
    published = round_view(rows[::10])  # the Foxglove copies carry float32 precision
    for topic in PUBLISHED:
        tl = L.topic(topic)
        cls = _classes(run, topic)
        raw = run.raw(topic)
        assert [t for t, _ in raw] == t_ns, topic
        for (tn, data), row in zip(raw, published, strict=True):
            m = cls.FromString(data)
            assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == tn
            if tl.kind == "pose":
                c = L.column(topic, "pose.position")
                p, q = m.pose.position, m.pose.orientation
                assert m.frame_id == tl.frame
                assert [p.x, p.y, p.z, q.x, q.y, q.z, q.w] == row[c:c + 7].tolist()
            elif tl.kind == "joint_state":
                cp, cv, ce = (L.column(topic, f) for f in ("position", "velocity", "effort"))
                assert [j.name for j in m.joints] == list(tl.names)
                for j, joint in enumerate(m.joints):
                    assert (joint.position, joint.velocity, joint.effort) == \
                        (row[cp + j], row[cv + j], row[ce + j])
            else:
                cf, ct = L.column(topic, "force"), L.column(topic, "torque")
                assert m.frame_id == tl.frame
                assert [m.force.x, m.force.y, m.force.z] == row[cf:cf + 3].tolist()
                assert [m.torque.x, m.torque.y, m.torque.z] == row[ct:ct + 3].tolist()
    cls = _classes(run, "/tf")
    for (tn, data), row in zip(run.raw("/tf"), published, strict=True):
        m = cls.FromString(data)
        assert [(f.parent_frame_id, f.child_frame_id) for f in m.transforms] == \
            [(p, c) for p, c, *_ in STATIC] + [(p, c) for p, c, _ in TF]
        for f in m.transforms:  # every transform is stamped with the row's time
            assert f.timestamp.seconds * 10**9 + f.timestamp.nanos == tn
        tool = m.transforms[3]
        c = L.column("/slave/pose", "pose.position")
        assert [tool.translation.x, tool.translation.y, tool.translation.z,
                tool.rotation.x, tool.rotation.y, tool.rotation.z, tool.rotation.w] == \
            row[c:c + 7].tolist()
        assert [m.transforms[1].rotation.z, m.transforms[1].translation.x] == \
            [0.7071067811865476, 0.9]
    (tn, data), = run.raw("/events")
    m = _classes(run, "/events").FromString(data)
    assert (tn, m.level, m.message, m.name) == (100_000_000, 3, "push", "twin")


def test_foxglove_encoding_is_foxglove_sdk_s(tmp_path):
    """With no zero among the doubles, every message is byte for byte what foxglove-sdk's
    own encoder writes (with zeros, ours keeps the explicit field, which decodes the same)."""
    from foxglove.messages import (
        FrameTransform,
        FrameTransforms,
        JointState,
        JointStates,
        Pose,
        PoseInFrame,
        Quaternion,
        Timestamp,
        Vector3,
    )

    from twin.log.writer import _ChunkBuilder

    rng = np.random.default_rng(5)
    rows = rng.uniform(0.1, 2.0, (3, L.width))
    rows[:, 0] = [0.25, 1.5, 1234.000000001]
    topics = ["/master/pose", "/master/joint_state"]
    static = [("world", "slave_base", (0.9, 0.1, 0.2), (0.1, 0.2, 0.3, 0.9273618495495704))]
    ft = fox.FoxgloveTopics(L, topics, static, TF[:1])
    t_ns = [round(t * 1e9) for t in rows[:, 0]]
    ref = ft.encode(rows, t_ns)
    built = _ChunkBuilder(ft, 1, [2, 3, 4], 100.0)
    enc = codec.BlockEncoder(L)
    records, index = built.records(enc.state, rows, *enc.plan(rows))
    assert index[0].tolist() == [1] + [2, 3, 4] * 3
    assert index[1].tolist() == [t_ns[0]] + [t for t in t_ns for _ in range(3)]
    kernel_msgs = []
    for off in index[2].tolist():
        size = struct.unpack_from("<Q", records, off + 1)[0]
        kernel_msgs.append(records[off + 31:off + 9 + size].tobytes())
    decoded = codec.BlockDecoder(L.width).decode(kernel_msgs[0])  # the /ticks block
    assert np.array_equal(bits(decoded), bits(rows))
    assert kernel_msgs[1:] == [m for row in ref for m in row]  # kernel == numpy reference

    def vec(c):
        return Vector3(x=r[c], y=r[c + 1], z=r[c + 2])

    def quat(c):
        return Quaternion(x=r[c], y=r[c + 1], z=r[c + 2], w=r[c + 3])

    for r, tn, msgs in zip(round_view(rows), t_ns, ref, strict=True):  # float32 precision
        ts = Timestamp(*divmod(tn, 10**9))
        c = L.column("/master/pose", "pose.position")
        assert msgs[0] == PoseInFrame(timestamp=ts, frame_id="master_base",
                                      pose=Pose(position=vec(c), orientation=quat(c + 3))).encode()
        tl = L.topic("/master/joint_state")
        cp = L.column(tl.topic, "position")
        assert msgs[1] == JointStates(timestamp=ts, joints=[
            JointState(name=n, position=r[cp + j], velocity=r[cp + 7 + j],
                       effort=r[cp + 14 + j]) for j, n in enumerate(tl.names)]).encode()
        s = L.column("/master/stylus", "pose.position")
        (p, ch, tr, q), = static
        assert msgs[2] == FrameTransforms(transforms=[
            FrameTransform(timestamp=ts, parent_frame_id=p, child_frame_id=ch,
                           translation=Vector3(x=tr[0], y=tr[1], z=tr[2]),
                           rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])),
            FrameTransform(timestamp=ts, parent_frame_id="master_base", child_frame_id="stylus",
                           translation=vec(s), rotation=quat(s + 3))]).encode()


def test_foxglove_rate_and_topics_are_configurable(tmp_path):
    rows = golden_rows("idle")[:200]
    write(tmp_path / "a.mcap", rows, foxglove_rate=25.0, foxglove_topics=["/slave/pose"])
    run = read_run(tmp_path / "a.mcap")
    assert set(run.channels) == {"/ticks", "/events", "/tf", "/slave/pose"}
    assert [t for t, _ in run.raw("/slave/pose")] == [k * 40_000_000 for k in range(5)]
    write(tmp_path / "b.mcap", rows, foxglove_rate=0)
    run = read_run(tmp_path / "b.mcap")
    assert set(run.channels) == {"/ticks", "/events"}
    assert np.array_equal(bits(run.rows()), bits(rows))
    with pytest.raises(ValueError, match="not a pose topic"):
        RunLogger(tmp_path / "c.mcap", tf_frames=[("a", "b", "/closure")])
    with pytest.raises(ValueError, match="no Foxglove message"):
        RunLogger(tmp_path / "d.mcap", foxglove_topics=["/closure"])


def test_mcap_s_own_readers_read_the_file(tmp_path):
    rows = golden_rows("contact")[:400]
    write(tmp_path / "a.mcap", rows, block=100, events=[(0.2, "info", "contact")])
    path = tmp_path / "a.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        n_fox = 40 * (len(PUBLISHED) + 1)
        assert summary.statistics.message_count == 4 + n_fox + 1
        assert summary.statistics.chunk_count == 4 == len(summary.chunk_indexes)
        assert sum(1 for _ in reader.iter_messages(topics=["/slave/pose"])) == 40
        assert [m.name for m in reader.iter_metadata()] == ["scenario", "run_end"]
    with open(path, "rb") as f:  # every CRC: chunks, data section, summary
        records = list(StreamReader(f, validate_crcs=True).records)
        assert type(records[-1]).__name__ == "Footer"
    with open(path, "rb") as f:
        assert sum(1 for _ in NonSeekingReader(f).iter_messages()) == 4 + n_fox + 1


# ---------------------------------------------------------------------- validation


def test_bad_blocks_are_rejected_before_anything_is_written(tmp_path):
    rows = golden_rows("idle")[:300]
    with RunLogger(tmp_path / "a.mcap") as log:
        log.write_block(rows[100:150])
        for bad, match in [
            (rows[100:150].astype(np.float32), "float64"),
            (rows[100:150, :-1], r"\(n >= 1, 143\)"),
            (rows[:0], r"\(n >= 1, 143\)"),
            (list(rows[150:160]), "float64"),
            (rows[140:160], "before the previous block"),
            (rows[150:160][::-1], "must not decrease"),
            (rows[150:260], "max_block"),
        ]:
            with pytest.raises(LogValidationError, match=match):
                log.write_block(bad)
        nan_t = rows[150:160].copy()
        nan_t[3, 0] = np.nan
        with pytest.raises(LogValidationError, match="finite"):
            log.write_block(nan_t)
        with pytest.raises(LogValidationError, match="level"):
            log.write_block(rows[150:160], [(0.15, "fatal", "x")])
        with pytest.raises(LogValidationError, match="finite"):
            log.event(float("inf"), "info", "x")
        with pytest.raises(LogValidationError, match="str"):
            log.event(0.2, "info", 42)
        log.write_block(rows[150:200])
    run = read_run(tmp_path / "a.mcap")
    assert np.array_equal(bits(run.rows()), bits(rows[100:200]))
    assert run.events() == []


def test_negative_time_is_rejected(tmp_path):
    rows = golden_rows("idle")[:10]
    rows[:, 0] -= 1.0
    with RunLogger(tmp_path / "a.mcap") as log, pytest.raises(LogValidationError,
                                                               match="negative"):
        log.write_block(rows)


def test_closed_logger_refuses_writes(tmp_path):
    log = RunLogger(tmp_path / "a.mcap")
    log.close()
    log.close()  # idempotent
    for call in (lambda: log.write_block(golden_rows("idle")[:5]),
                 lambda: log.event(0.0, "info", "x"), lambda: log.add_metadata("a", {})):
        with pytest.raises(RuntimeError, match="closed"):
            call()
    other = RunLogger(tmp_path / "b.mcap")
    with pytest.raises(ValueError, match="status"):
        other.close("done")
    other.close()
    assert read_run(tmp_path / "b.mcap").status == "completed"


def test_a_writer_thread_failure_reaches_the_caller(tmp_path, monkeypatch):
    log = RunLogger(tmp_path / "a.mcap")
    rows = golden_rows("idle")

    def broken(rows):
        raise OSError("disk full")

    monkeypatch.setattr(log._thread._args[2], "plan", broken)  # the thread's BlockEncoder
    log.write_block(rows[:10])  # handed over; the thread fails on it
    with pytest.raises(RuntimeError, match="disk full"):
        for s in range(10, len(rows), 10):  # the next hand-over sees the failure
            log.write_block(rows[s:s + 10])
    with pytest.raises(RuntimeError, match="disk full"):
        log.close()
    run = read_run(tmp_path / "a.mcap")  # the file is still finished, without the block
    assert run.complete and run.rows().shape == (0, L.width)


def test_a_block_behind_a_failed_item_is_released(tmp_path, monkeypatch):
    """The writer fails on a metadata record; the block queued behind it is let go (not
    written), so the next hand-over raises the failure instead of waiting forever."""
    import threading
    import time

    log = RunLogger(tmp_path / "a.mcap")
    writer = log._thread._args[1]  # the thread's McapWriter

    def broken(name, values):
        time.sleep(0.2)  # meanwhile the first block is queued behind this record
        raise OSError("disk full")

    monkeypatch.setattr(writer, "add_metadata", broken)
    rows = golden_rows("idle")
    log.add_metadata("extra", {"a": 1})
    result = []

    def hand_over():
        try:
            log.write_block(rows[:10])  # queued behind the failing record, or refused
            log.write_block(rows[10:20])
        except RuntimeError as e:
            result.append(str(e))

    t = threading.Thread(target=hand_over)
    t.start()
    t.join(10)
    assert not t.is_alive() and "disk full" in result[0]
    with pytest.raises(RuntimeError, match="disk full"):
        log.close()


def _held_writer(monkeypatch):
    """A writer thread that writes each block only once the test releases the semaphore
    returned (one release, one block on disk)."""
    import threading

    from twin.log import writer as W

    real = W._ChunkBuilder.write
    go = threading.Semaphore(0)

    def held(self, *args):
        go.acquire()
        real(self, *args)

    monkeypatch.setattr(W._ChunkBuilder, "write", held)
    return go


def test_at_most_one_block_is_in_flight(tmp_path, monkeypatch):
    """A slow disk holds the caller up: after each hand-over at most the block just handed
    over is not on disk (a killed run loses it and the caller's unhanded rows, no more)."""
    go = _held_writer(monkeypatch)
    rows = golden_rows("idle")[:500]
    with RunLogger(tmp_path / "a.mcap") as log:
        behind = []
        for s in range(0, 500, 50):
            log.write_block(rows[s:s + 50])  # waits while the previous block is held
            behind.append(log.rows - log.writer_stats()["rows_on_disk"])
            go.release()
    assert behind == [50] * 10  # exactly the block just handed over, each time
    assert read_run(tmp_path / "a.mcap").rows().shape == (500, L.width)


def _handoff_rows(n=50, t0=0.0, width=8):
    rows = np.random.default_rng(3).normal(size=(n, width))
    rows[:, 0] = t0 + 1e-3 * np.arange(n)
    return rows


def test_a_kernel_hands_a_block_over_only_when_none_is_in_flight():
    """``hand_over`` (the kernel's side of twin.log.handoff): a block goes over (copied,
    counted, one byte on the pipe) only while nothing is in flight; once it is on disk the
    next goes; a refusal changes nothing."""
    from twin.log._kernels import hand_over
    from twin.log.handoff import HS_HANDED, HS_N, HS_ROWS, HS_T_LAST, TAG_KERNEL, Handoff

    ho = Handoff(8, 0.1)
    try:
        buf, hs, wake = ho.kernel_args()
        a, b = _handoff_rows(), _handoff_rows(t0=0.05)
        assert hand_over(a, buf, hs, wake)
        assert os.read(ho.read_fd, 16) == bytes([TAG_KERNEL])
        assert np.array_equal(bits(buf[:50]), bits(a))
        assert (hs[HS_HANDED], hs[HS_N], hs[HS_ROWS], hs[HS_T_LAST]) == (1, 50, 50, a[-1, 0])
        before = hs.copy()
        assert not hand_over(b, buf, hs, wake)  # the first is in flight
        assert np.array_equal(hs, before) and np.array_equal(bits(buf[:50]), bits(a))
        ho.on_disk()
        assert hand_over(b, buf, hs, wake)
        assert (hs[HS_HANDED], hs[HS_ROWS], hs[HS_T_LAST]) == (2, 100, b[-1, 0])
        assert os.read(ho.read_fd, 16) == bytes([TAG_KERNEL])
    finally:
        ho.close()


@pytest.mark.parametrize("what", ["times", "width", "too long", "closed", "no wake-up"])
def test_a_kernel_s_refused_block_leaves_the_hand_over_as_it_was(what):
    """Rows Python's write_block would refuse (out of order, the wrong width, longer than
    the buffer), a logger no longer open, and a wake-up byte that cannot be written (the
    writer would never see the block): refused, the counters and the pipe untouched, so
    that Python hands the rows over (and names the problem)."""
    from twin.log._kernels import hand_over
    from twin.log.handoff import HS_MAX_BLOCK, Handoff

    ho = Handoff(8, 0.1)
    try:
        buf, hs, wake = ho.kernel_args()
        assert hand_over(_handoff_rows(), buf, hs, wake)
        os.read(ho.read_fd, 16)
        ho.on_disk()
        rows = _handoff_rows(t0=0.05)
        if what == "times":
            rows[:, 0] -= 0.01  # before the last block's end
        elif what == "width":
            rows = _handoff_rows(t0=0.05, width=9)
        elif what == "too long":
            rows = _handoff_rows(n=101, t0=0.05)
            hs[HS_MAX_BLOCK] = 1.0  # not what refuses it
        elif what == "closed":
            ho.stop_kernels()
        else:
            wake[0] = -1  # write(2) fails (EBADF)
        before = hs.copy()
        assert not hand_over(rows, buf, hs, wake)
        assert np.array_equal(hs, before)
        os.set_blocking(ho.read_fd, False)
        with pytest.raises(BlockingIOError):
            os.read(ho.read_fd, 16)
    finally:
        ho.close()


def test_python_hand_overs_wait_for_a_kernel_s_block_on_disk(tmp_path, monkeypatch):
    """A block from a kernel and then blocks from Python: each Python hand-over waits until
    the block before, the kernel's included, is on disk; the log has them in order."""
    from twin.log._kernels import hand_over

    go = _held_writer(monkeypatch)
    rows = golden_rows("idle")[:150]
    with RunLogger(tmp_path / "a.mcap") as log:
        assert hand_over(rows[:50], *log.kernel_handoff())
        assert not hand_over(rows[50:100], *log.kernel_handoff())  # one in flight
        behind = []
        for s in (50, 100):
            go.release()
            log.write_block(rows[s:s + 50])
            behind.append(log.rows - log.writer_stats()["rows_on_disk"])
        go.release()
    assert behind == [50, 50]
    assert np.array_equal(bits(read_run(tmp_path / "a.mcap").rows()), bits(rows))
    with pytest.raises(RuntimeError, match="closed"):
        log.kernel_handoff()


# ---------------------------------------------------------------------- interrupted runs


def test_exception_in_the_block_leaves_a_finished_file_saying_error(tmp_path):
    path = tmp_path / "a.mcap"
    rows = golden_rows("free-motion-none")[:100]
    with pytest.raises(RuntimeError, match="solver diverged"):
        with RunLogger(path, metadata={"seed": 5}) as log:
            log.write_block(rows[:50])
            log.write_block(rows[50:])
            raise RuntimeError("solver diverged")
    run = read_run(path)
    assert run.complete and run.status == "error"
    assert run.metadata["run_end"]["reason"] == "RuntimeError: solver diverged"
    assert run.metadata["run_end"]["t_end"] == rows[-1, 0] == 0.099
    assert run.metadata["run_end"]["rows"] == 100
    assert run.events()[-1] == (0.099, "error", "run error: RuntimeError: solver diverged")
    assert np.array_equal(bits(run.rows()), bits(rows)) and run.metadata["scenario"]["seed"] == 5


def test_keyboard_interrupt_in_the_block_leaves_a_finished_file_saying_interrupted(tmp_path):
    path = tmp_path / "a.mcap"
    try:
        with RunLogger(path) as log:
            rows = golden_rows("idle")[:501]
            for s in range(0, 501, 100):
                log.write_block(rows[s:s + 100])
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    else:
        pytest.fail("KeyboardInterrupt was swallowed")
    run = read_run(path)
    assert run.complete and run.status == "interrupted"
    assert run.metadata["run_end"]["reason"] == "KeyboardInterrupt"
    assert run.events()[-1] == (0.5, "warning", "run interrupted: KeyboardInterrupt")


class _InterruptedScene:
    """A scene whose bytes are asked for while the logger starts: an interruption there."""

    def __bytes__(self):
        raise KeyboardInterrupt


def _sigterm_while_loading(*args):
    from twin.cli import Terminated

    raise Terminated("SIGTERM")


@pytest.mark.parametrize("where", ["scene", "kernels"])
def test_an_interruption_while_the_logger_starts_leaves_a_file_saying_so(where, tmp_path,
                                                                         monkeypatch):
    """A SIGTERM or Ctrl-C between the file's creation and the first block (while the
    scene is written, or while the logger's kernels load: under load that outlasts the half
    second the CLI's SIGTERM test waits) finishes the file with a ``run_end`` saying
    interrupted, no rows, the reason as a run records it: never a file without one (the
    CLI's test saw a KeyError)."""
    import twin.log.writer as W

    path = tmp_path / "a.mcap"
    if where == "kernels":  # the CLI's SIGTERM (its Terminated) lands in the warm-up
        monkeypatch.setattr(W, "_warm_up", _sigterm_while_loading)
        with pytest.raises(KeyboardInterrupt):
            RunLogger(path)
    else:
        with pytest.raises(KeyboardInterrupt):
            RunLogger(path, scene=_InterruptedScene())
    run = read_run(path)
    assert run.complete and run.status == "interrupted"
    assert run.metadata["run_end"]["rows"] == 0 and run.metadata["run_end"]["t_end"] == 0.0
    assert run.metadata["run_end"]["reason"] == {"kernels": "SIGTERM",
                                                 "scene": "KeyboardInterrupt"}[where]


def test_a_signal_whose_exception_was_dropped_is_raised_at_the_next_block(tmp_path):
    """The logger's handler raises the signal as an exception; raised inside a ctypes
    callback (numba compiling the loop's first block through LLVM's) it is printed and
    dropped, and the run would go on: the next write_block raises it again, and the file
    ends saying interrupted."""
    import signal as sg

    path = tmp_path / "a.mcap"
    rows = golden_rows("idle")[:200]
    with pytest.raises(KeyboardInterrupt):
        with RunLogger(path) as log:
            log.write_block(rows[:100])
            try:  # what the callback did with it
                log._raise_signal(sg.SIGINT)
            except KeyboardInterrupt:
                pass
            log.write_block(rows[100:])
    run = read_run(path)
    assert run.complete and run.status == "interrupted" and len(run.rows()) == 100
    assert run.metadata["run_end"]["reason"] == "KeyboardInterrupt (SIGINT, Ctrl-C)"


needs_default_sigint = pytest.mark.skipif(
    signal.getsignal(signal.SIGINT) is not signal.default_int_handler,
    reason="SIGINT is handled by someone else here")
needs_default_sigterm = pytest.mark.skipif(
    signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL,
    reason="SIGTERM is handled by someone else here")


@needs_default_sigint
def test_real_sigint_is_a_keyboard_interrupt_recorded_as_such(tmp_path):
    path = tmp_path / "a.mcap"
    rows = golden_rows("idle")
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with RunLogger(path) as log:
            log.write_block(rows[:50])
            os.kill(os.getpid(), signal.SIGINT)
            for s in range(50, len(rows), 50):  # the signal arrives here at the latest
                log.write_block(rows[s:s + 50])
    assert signal.getsignal(signal.SIGINT) is before  # handler restored
    run = read_run(path)
    assert run.complete and run.status == "interrupted"
    assert run.metadata["run_end"]["reason"] == "KeyboardInterrupt (SIGINT, Ctrl-C)"
    assert run.events()[-1][2] == "run interrupted: KeyboardInterrupt (SIGINT, Ctrl-C)"
    n = len(run.rows())
    assert n % 50 == 0 and np.array_equal(bits(run.rows()), bits(rows[:n]))


@needs_default_sigint
def test_ctrl_c_during_close_waits_for_the_finished_file(tmp_path, monkeypatch):
    path = tmp_path / "a.mcap"
    log = RunLogger(path)
    log.__enter__()
    log.write_block(golden_rows("idle")[:50])
    join = log._thread.join
    sent = []

    def interrupted_join(timeout=None):
        if not sent:  # one Ctrl-C (a second one during close() would be raised at once)
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)  # the handler runs during close(): deferred
        join(timeout)

    monkeypatch.setattr(log._thread, "join", interrupted_join)
    log.__exit__(None, None, None)  # no KeyboardInterrupt escapes
    run = read_run(path)
    assert run.complete and run.status == "completed" and len(run.rows()) == 50


@needs_default_sigterm
def test_sigterm_ends_the_run_as_interrupted(tmp_path):
    path = tmp_path / "a.mcap"
    rows = golden_rows("idle")
    with pytest.raises(SystemExit) as info:
        with RunLogger(path) as log:
            log.write_block(rows[:50])
            # the logger owns SIGTERM (a handler another test left, Ray's, once took it)
            assert signal.getsignal(signal.SIGTERM) == log._on_signal
            os.kill(os.getpid(), signal.SIGTERM)
            for s in range(50, len(rows), 50):
                log.write_block(rows[s:s + 50])
    assert info.value.code == 128 + signal.SIGTERM
    run = read_run(path)
    assert run.complete and run.status == "interrupted"
    assert run.metadata["run_end"]["reason"] == "SIGTERM"


def test_a_logger_dropped_without_close_finishes_its_file(tmp_path):
    path = tmp_path / "a.mcap"
    log = RunLogger(path)
    rows = golden_rows("idle")[:251]
    for s in range(0, 251, 50):
        log.write_block(rows[s:s + 50])
    with pytest.warns(ResourceWarning, match="was not closed"):
        del log
    run = read_run(path)
    assert run.complete and run.status == "error"
    assert "garbage-collected" in run.metadata["run_end"]["reason"]
    assert run.events()[-1][:2] == (0.25, "error")


# ---------------------------------------------------------------------- killed and cut runs


@pytest.mark.parametrize("kill_after", [1, 7, 20])
def test_a_killed_run_loses_at_most_the_last_block(tmp_path, kill_after):
    """SIGKILL right after write_block returns: no handler runs.  Every block before the one
    just handed over is on disk (write_block waited for it), that one maybe: with the loop's
    50-row blocks at 1 kHz a kill loses at most 50 ms of handed-over rows (plus whatever the
    loop had not handed over yet: its open block, another 50 ms at most)."""
    path = tmp_path / "killed.mcap"
    result = py(f"""
        import os, signal
        import numpy as np
        from twin.log import RunLogger
        from twin.log.golden import load_golden, rows_from_arrays
        rows = rows_from_arrays(load_golden("free-motion-none"))
        np.save({str(tmp_path / "rows.npy")!r}, rows)
        log = RunLogger({str(path)!r}, metadata={{"seed": 9}})
        log.event(0.0, "info", "started")
        for k in range({kill_after}):
            log.write_block(rows[50 * k:50 * k + 50])
        os.kill(os.getpid(), signal.SIGKILL)
    """, tmp_path)
    assert result.returncode == -signal.SIGKILL, result.stderr
    rows = np.load(tmp_path / "rows.npy")
    run = read_run(path)
    assert not run.complete and run.status == "unfinished" and run.error
    assert "run_end" not in run.metadata and run.metadata["scenario"]["seed"] == 9
    n = len(run.rows())
    assert n in (50 * (kill_after - 1), 50 * kill_after)
    assert np.array_equal(bits(run.rows()), bits(rows[:n]))
    if n:
        assert run.events() == [(0.0, "info", "started")]
    # mcap's streaming reader yields the same complete chunks, then stops at the missing end
    with open(path, "rb") as f, pytest.raises(Exception):  # noqa: B017
        for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
            pass


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("cut") / "full.mcap"
    rows = golden_rows("contact")[:600]
    write(path, rows, block=50, events=[(0.3, "warning", "contact")])
    return path, rows


@settings(max_examples=60, deadline=None, suppress_health_check=FIXTURE_OK)
@given(cut=st.floats(0, 1))
def test_a_file_cut_anywhere_reads_every_complete_block(tmp_path, full_log, cut):
    full, rows = full_log
    data = full.read_bytes()
    n = int(cut * len(data))
    part = tmp_path / "part.mcap"
    part.write_bytes(data[:n])
    try:
        run = read_run(part)
    except ValueError as e:  # cut before the layout and the scenario record are complete
        assert "not an MCAP file" in str(e) or "log format" in str(e)
        return
    assert run.complete == (n == len(data))
    got = run.rows()
    assert len(got) % 50 == 0 and np.array_equal(bits(got), bits(rows[:len(got)]))
    if run.complete:
        assert len(got) == 600
    if got.size:  # the scenario record is written before the first block
        assert run.metadata["scenario"]["scenario"] == "test"
    else:
        assert run.metadata.get("scenario", {"scenario": "test"})["scenario"] == "test"


def test_file_read_while_the_writer_is_open(tmp_path):
    rows = golden_rows("idle")[:150]
    with RunLogger(tmp_path / "a.mcap") as log:
        log.write_block(rows[:100])
        log.flush()
        run = read_run(tmp_path / "a.mcap")
        assert not run.complete and run.status == "unfinished" and len(run.rows()) == 100
        log.write_block(rows[100:])
    assert len(read_run(tmp_path / "a.mcap").rows()) == 150


# ---------------------------------------------------------------------- other files


def _format1_file(path: Path, with_scenario: bool = True) -> None:
    """A log as format 1 wrote them: JSON channels, log_format "1" in scenario."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(library="twin.log 1; python mcap 1.6.0")
        sid = w.register_schema("twin.Closure", "jsonschema", b'{"type":"object"}')
        cid = w.register_channel("/closure", "json", sid)
        if with_scenario:
            w.add_metadata("scenario", {"log_format": '"1"', "scenario": "idle"})
        w.add_message(cid, 0, b'{"violation_max":0.0}', 0)
        w.finish()


def test_a_format_1_log_is_refused_in_one_line(tmp_path):
    path = tmp_path / "old.mcap"
    _format1_file(path)
    with pytest.raises(LogFormatError) as info:
        read_run(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    assert "log format 1" in msg and "log format 2, 3, 4 or 5 only" in msg
    _format1_file(path, with_scenario=False)
    with pytest.raises(LogFormatError, match="log format 1"):
        read_run(path)


def test_reading_something_that_is_not_mcap_raises(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_run(path)
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_run(path)


def test_twin_log_imports_no_simulator_and_reading_no_compiler(tmp_path):
    rows_path = tmp_path / "a.mcap"
    write(rows_path, golden_rows("idle")[:60])
    result = py(f"""
        import sys
        import twin.log
        run = twin.log.read_run({str(rows_path)!r})
        run.rows(), run.events()
        bad = [m for m in sys.modules if m.split(".")[0] in ("mujoco", "dm_control", "numba")
               or m.startswith("twin.sim")]
        assert not bad, bad
    """, tmp_path)
    assert result.returncode == 0, result.stderr


def test_foxglove_copies_are_the_values_at_float32_precision():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.standard_normal(1000) * 10.0 ** rng.integers(-12, 12, 1000),
                        [0.0, -0.0, np.inf, -np.inf, np.nan, 1e300, -1e-300,
                         np.finfo(np.float64).max]])
    r = round_view(x)
    finite = np.isfinite(x)
    assert np.array_equal(np.isnan(r), np.isnan(x)) and np.array_equal(r[~finite & ~np.isnan(x)],
                                                                       x[~finite & ~np.isnan(x)])
    assert np.all(np.abs(r[finite] - x[finite]) <= np.abs(x[finite]) * 2.0 ** -24)
    assert np.all(np.signbit(r) == np.signbit(x))
    low = r[finite][:-1].view(np.uint64) & np.uint64((1 << 29) - 1)  # all but the max double
    assert np.all(low == 0)
    normal = finite & (np.abs(x) > 1e-30) & (np.abs(x) < 1e30)  # where float32 has the range
    assert np.array_equal(r[normal], x[normal].astype(np.float32).astype(np.float64))
    assert r[-1] == x[-1]  # rounding would carry to inf: kept



@pytest.mark.parametrize("rate", [37.0, 100.0, 333.0])
def test_the_published_rows_rule_is_the_compiled_publisher_s(rate, tmp_path):
    """twin.log.fox.published_rows (the writer's derived messages, Run.published, the live
    server) picks exactly the rows the compiled publisher stamped on the pose topics, at
    rates that do not divide the 1 kHz ticks, and continues across blocks from last_k."""
    from twin.log.fox import published_rows

    rows = golden_rows("free-motion-none")[:700]
    write(tmp_path / "a.mcap", rows, foxglove_rate=rate)
    run = read_run(tmp_path / "a.mcap")
    stamps = [t for t, _ in run.raw("/slave/pose")]
    assert [round(float(t) * 1e9) for t in rows[run.published(), 0]] == stamps
    assert len(stamps) == pytest.approx(0.7 * rate, abs=1)
    pub, last = [], -1  # the same, block by block
    for s in range(0, len(rows), 50):
        p, _, last = published_rows(rows[s:s + 50, 0], rate, last)
        pub += (p + s).tolist()
    assert pub == run.published().tolist()
