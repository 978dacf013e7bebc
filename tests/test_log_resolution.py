"""The log's resolution (twin.log.resolution): which columns are rounded and how, that the
rounding is bounded, idempotent and keeps NaN, infinities and large values, that ``twin run``
writes the loop's rows at it (and bit for bit with ``--exact-log``), and that it is stored
in the log and read back."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin import scenarios
from twin.log import RunLogger, read_run
from twin.log.fox import round_view
from twin.log.reader import LogError
from twin.log.resolution import QUANTUM, RULES, Resolution, teleop_resolution
from twin.log.ticks import TELEOP_LAYOUT, TickLayout, TopicLayout
from twin.teleop.run import IDEAL_LAYOUT, RowsSink, run_scenario

RES = teleop_resolution()
L = TELEOP_LAYOUT


def _cols(rule: str) -> np.ndarray:
    return np.flatnonzero(RES.kinds == RULES.index(rule))


def test_teleop_rules_keep_time_device_io_and_packet_flags_exact():
    exact = {(t, f) for t, f, r in RES.describe() if r == "exact"}
    assert exact == {("/master/motors", "counts"), ("/master/motors", "voltage"),
                     ("/network", "age"), ("/network", "arrived")}
    assert RES.kinds[0] == RULES.index("exact")  # the time
    assert {(t, f) for t, f, r in RES.describe() if r == "float32"} == {
        ("/closure", "violation_max"), ("/loop/timing", "controller_s")}
    assert RES.rule("/slave/joint_state", "velocity") == "quantum"
    assert RES.rule("/slave/wrench", "force") == "quantum"  # whole F/T counts: unchanged
    # the ideal network's layout is a part of the row; the same rules
    ideal = teleop_resolution(IDEAL_LAYOUT)
    np.testing.assert_array_equal(ideal.kinds, RES.kinds[:IDEAL_LAYOUT.width])
    assert teleop_resolution(exact=[("/slave/pose", "pose.position")]).rule(
        "/slave/pose", "pose.position") == "exact"


def test_fields_outside_the_teleop_layout_are_kept_exactly():
    other = TickLayout((TopicLayout("/mine", "scalar", (("x", 2),)),))
    assert teleop_resolution(other).lossless


def test_a_bad_field_or_rule_is_refused_naming_the_alternatives():
    with pytest.raises(KeyError, match="not in the tick layout; known"):
        Resolution(L, {("/slave/pose", "nope"): "quantum"})
    with pytest.raises(ValueError, match=r"'coarse' is not one of \('exact', 'float32', "):
        Resolution(L, {("/slave/pose", "pose.position"): "coarse"})


def _rows(n=200, seed=3) -> np.ndarray:
    """Rows with the magnitudes of a loop's: values from 1e-12 to 1e3, both signs."""
    rng = np.random.default_rng(seed)
    rows = rng.standard_normal((n, L.width)) * 10.0 ** rng.uniform(-12, 3, (n, L.width))
    rows[:, 0] = np.arange(n) * 1e-3
    return rows


def test_quantum_columns_are_the_nearest_whole_multiples():
    rows = _rows()
    out = RES.apply(rows)
    q = _cols("quantum")
    k = out[:, q] / QUANTUM
    np.testing.assert_array_equal(k, np.round(k))  # whole multiples
    assert np.max(np.abs(out[:, q] - rows[:, q])) <= QUANTUM / 2
    # nearest, ties to even: 0.5 and 2.5 quanta go down, 1.5 up
    t = rows.copy()
    t[:3, q[0]] = np.array([0.5, 1.5, 2.5]) * QUANTUM
    np.testing.assert_array_equal(RES.apply(t)[:3, q[0]], np.array([0.0, 2.0, 2.0]) * QUANTUM)


def test_exact_and_float32_columns():
    rows = _rows()
    out = RES.apply(rows)
    e, f = _cols("exact"), _cols("float32")
    np.testing.assert_array_equal(out[:, e].view(np.uint64), rows[:, e].view(np.uint64))
    np.testing.assert_array_equal(out[:, f].view(np.uint64),
                                  round_view(rows[:, f]).view(np.uint64))
    # 24 significant bits: within half a unit of the 24th bit, 2**-24 of the value
    x, y = rows[:, f], out[:, f]
    assert (np.abs(y - x) <= 2.0 ** -24 * np.abs(x)).all() and (y != x).mean() > 0.9


def test_nan_infinities_large_values_and_zeros():
    q = _cols("quantum")[0]
    special = np.array([np.nan, np.inf, -np.inf, 2.0 ** 28, -(2.0 ** 28) - 0.5, 1e300,
                        -0.0, -1e-12, 1e-300, 2.0 ** 28 - QUANTUM / 4])
    rows = np.zeros((len(special), L.width))
    rows[:, q] = special
    got = RES.apply(rows)[:, q]
    assert np.isnan(got[0]) and got[1] == np.inf and got[2] == -np.inf  # never a number
    # from 2**28 up every float64 is a whole multiple already: kept as it is
    np.testing.assert_array_equal(got[3:6], special[3:6])
    # zeros of either sign, and what rounds to zero, are +0.0 (FIXED codes them)
    assert not np.signbit(got[6:9]).any() and (got[6:9] == 0.0).all()
    assert got[9] == 2.0 ** 28  # the nearest multiple, not a kept value


def test_rows_given_are_not_changed():
    rows = _rows()
    before = rows.copy()
    RES.apply(rows)
    np.testing.assert_array_equal(rows.view(np.uint64), before.view(np.uint64))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
                min_size=1, max_size=40))
def test_idempotent_and_bounded_whatever_the_values(values):
    q = _cols("quantum")
    rows = np.zeros((len(values), L.width))
    rows[:, q] = np.asarray(values)[:, None]
    once = RES.apply(rows)
    twice = RES.apply(once)
    np.testing.assert_array_equal(twice.view(np.uint64), once.view(np.uint64))
    x, y = rows[:, q], once[:, q]
    fin = np.isfinite(x)
    assert (np.abs(y[fin] - x[fin]) <= QUANTUM / 2).all()
    np.testing.assert_array_equal(np.isnan(y), np.isnan(x))
    np.testing.assert_array_equal(y[np.isinf(x)], x[np.isinf(x)])


def test_json_round_trip_and_malformed_descriptions():
    back = Resolution.from_json(L, RES.to_json())
    np.testing.assert_array_equal(back.kinds, RES.kinds)
    assert json.loads(RES.to_json())["quantum"] == QUANTUM == back.quantum
    # another twin's quantum is read (and applied) as it says
    other = Resolution.from_json(L, RES.to_json().replace("5.960464477539063e-08", "0.0009765625"))
    assert other.quantum == 2.0 ** -10 and other.apply(np.full((1, L.width), 0.3))[0, 1] == \
        307 * 2.0 ** -10
    q = '{"quantum": 5.960464477539063e-08, '
    for bad in ("{", '{"quantum": 1e-3, "columns": []}', q[:-2] + "}", q + '"columns": {}}',
                q + '"columns": [[0, 1, "quantum"]]}', q + '"columns": [[140, 9, "quantum"]]}',
                q + '"columns": [[1, 1, "coarse"]]}', q + '"columns": [[1, 1, "exact"]]}',
                q + '"columns": [[1.9, 1, "quantum"]]}', q + '"columns": [[1, true, "quantum"]]}',
                q + '"columns": [[5, 3, "quantum"], [6, 1, "float32"]]}',  # overlapping
                q + '"columns": [[5, 3, "quantum"], [1, 1, "float32"]]}',  # not ascending
                q + '"columns": [[1, 0, "quantum"]]}', q + '"columns": [[1, 1]]}',
                q + '"columns": [[1, 3, "quantum"]]}',  # a part of a field (position: 7)
                q + '"columns": [[2, 6, "quantum"]]}',
                '{"quantum": 2, "columns": []}', '{"quantum": true, "columns": []}',
                '{"quantum": ' + "[" * 100_000 + "]" * 100_000 + ', "columns": []}'):
        with pytest.raises(ValueError, match="malformed resolution"):
            Resolution.from_json(L, bad)
    assert Resolution.from_json(L, '{"quantum": 1, "columns": [[1, 7, "quantum"]]}').quantum \
        == 1.0  # the integer a JSON writer may emit


def test_a_logger_refuses_a_resolution_of_another_layout(tmp_path):
    with pytest.raises(ValueError, match=r"resolution: made for another layout \(143 columns; "
                                         r"this logger's has 110\)"):
        RunLogger(tmp_path / "a.mcap", {}, layout=IDEAL_LAYOUT, resolution=RES)
    same_width = TickLayout((TopicLayout("/mine", "scalar", (("x", 142),)),))
    with pytest.raises(ValueError, match=r"another layout \(of as many columns\)"):
        RunLogger(tmp_path / "a.mcap", {}, layout=same_width, resolution=RES)
    with pytest.raises(ValueError, match="resolution: expected a twin.log.resolution.Resolution "
                                         "or None, got str"):
        RunLogger(tmp_path / "a.mcap", {}, resolution="quantum")
    assert not (tmp_path / "a.mcap").exists()


def test_bad_arguments_are_refused_naming_what_was_wrong():
    with pytest.raises(KeyError, match="/slave/pose:pose.positon is not in the tick layout"):
        teleop_resolution(exact=[("/slave/pose", "pose.positon")])
    for bad in (("/network", "energy"), ["/network:energy"]):  # a bare pair, a joined name
        with pytest.raises(ValueError, match="exact: expected .topic, field. pairs of strings"):
            teleop_resolution(exact=bad)
    with pytest.raises(ValueError, match=r"rows: expected \(n, 143\) values, got shape \(3, 148\)"):
        RES.apply(np.zeros((3, 148)))
    with pytest.raises(ValueError, match=r"got shape \(143,\)"):
        RES.apply(np.zeros(143))
    for q in (0.0, 3e-8, 2.0 ** -61, 2.0, float("nan"), True, 2):
        with pytest.raises(ValueError, match="quantum: expected a power of two"):
            Resolution(L, {}, quantum=q)


@pytest.fixture(scope="module")
def contact_logs(tmp_path_factory):
    """The same contact run (0.6 s) logged as ``twin run`` does and with ``--exact-log``."""
    d = tmp_path_factory.mktemp("resolution")
    p = scenarios.parameters("contact", duration=0.6, seed=2)
    default = read_run(run_scenario("contact", p, d / "default", progress=False)["log"])
    exact = read_run(run_scenario("contact", p, d / "exact", progress=False,
                                  exact_log=True)["log"])
    return default, exact


def test_twin_run_writes_the_loop_s_rows_at_the_resolution(contact_logs):
    default, exact = contact_logs
    assert exact.resolution is None and exact.channel_metadata["/ticks"]["resolution"] == "exact"
    res = default.resolution
    assert res is not None and res.to_json() == teleop_resolution(default.layout).to_json()
    assert default.layout == IDEAL_LAYOUT  # the thesis's loop: no /network columns
    want, got = res.apply(exact.rows()), default.rows()
    timing = L.column("/loop/timing", "controller_s")  # the wall clock differs between runs
    want, got = np.delete(want, timing, 1), np.delete(got, timing, 1)
    np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
    assert len(got) == 600
    # and the exact log holds the loop's own values: they are not all on the grid
    q = np.flatnonzero(res.kinds == RULES.index("quantum"))
    assert (exact.rows()[:, q] != res.apply(exact.rows())[:, q]).mean() > 0.5
    # the closure violation (float32 rule): 24 significant bits in the log, not in the exact
    # one; the compared rows above are those values, so the rule is the one applied
    c = L.column("/closure", "violation_max")
    v_log, v_exact = default.rows()[:, c], exact.rows()[:, c]
    np.testing.assert_array_equal(round_view(v_log), v_log)
    assert (round_view(v_exact) != v_exact).mean() > 0.9 and (v_exact > 0).all()


def test_a_study_without_logs_sees_the_rows_at_the_log_s_resolution(contact_logs):
    default, _ = contact_logs
    p = scenarios.parameters("contact", duration=0.6, seed=2)
    sink = RowsSink()
    run_scenario("contact", p, default.path.parent / "mem", progress=False, sink=sink)
    mem = sink.run()
    assert mem.resolution is not None
    timing = L.column("/loop/timing", "controller_s")
    # the sink keeps the whole row; the log drops the ideal network's columns (the last)
    w = default.layout.width
    a, b = np.delete(mem.rows()[:, :w], timing, 1), np.delete(default.rows(), timing, 1)
    np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64))
    # the whole row, /network too, is the exact sink's at the resolution; exact_log: exact
    sink_exact = RowsSink()
    run_scenario("contact", p, default.path.parent / "mem", progress=False, sink=sink_exact,
                 exact_log=True)
    ex = sink_exact.run()
    assert ex.resolution is None and mem.resolution.layout == L
    a = np.delete(mem.rows(), timing, 1)
    b = np.delete(RES.apply(ex.rows()), timing, 1)
    np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64))
    assert not np.array_equal(np.delete(ex.rows(), timing, 1), a)


def test_a_malformed_resolution_in_a_log_is_one_line_naming_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(Resolution, "to_json", lambda self: '{"quantum": 5.960464477539063e-08}')
    path = tmp_path / "bad.mcap"
    with RunLogger(path, {}, resolution=RES) as log:
        log.write_block(_rows(5))
    with pytest.raises(LogError, match=r"bad\.mcap: the /ticks channel's layout, frames or "
                                       r"resolution are unreadable \(ValueError: malformed "
                                       r"resolution: 'columns'\)") as e:
        read_run(path)
    assert "\n" not in str(e.value)


def _walk(a, b, path=""):
    """``(path, a, b)`` of every leaf of two metrics dicts."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            yield from _walk(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            yield from _walk(x, y, f"{path}[{i}]")
    else:
        yield path, a, b


def test_the_report_s_metrics_are_those_of_the_exact_log(contact_logs):
    """Every count, flag and event of the report is the same; every figure agrees to a
    relative 1e-4 plus 1e-5 in its unit (m, deg, N, s).  Measured with QUANTUM patched:
    the largest difference is 0.21 of that bound at 2**-24, 0.95 at 2**-20, 19 times it at
    2**-16 and 1,800 times at 2**-12 (the orientation figures, in degrees: a quantum of
    6e-8 rad is 3.4e-6 deg)."""
    from twin.report import compute_metrics

    default, exact = contact_logs
    a, b = compute_metrics(default.path), compute_metrics(exact.path)
    # the report says how finely each log kept its rows
    assert a.pop("log_resolution").startswith("5.96e-08 SI units (quantum")
    assert b.pop("log_resolution") == "exact"
    floats = 0
    for path, x, y in _walk(a, b):
        if path == "/source" or "controller" in path or "timing" in path:
            continue  # the file's name; the wall-clock timing differs between runs
        if isinstance(x, float) and isinstance(y, float):
            floats += 1
            if np.isnan(x) or np.isnan(y):
                assert np.isnan(x) and np.isnan(y), path
            else:
                assert abs(x - y) <= 1e-4 * max(abs(x), abs(y)) + 1e-5, (path, x, y)
        else:
            assert x == y, (path, x, y)
    assert floats > 20


def test_a_log_of_format_4_reads_as_exact_and_a_format_4_reader_refuses_format_5(
        tmp_path, monkeypatch):
    """Format 4 had no resolution: its rows are exact.  A twin that reads formats up to 4
    refuses a format-5 log in one line instead of taking rounded rows for exact ones."""
    import twin.log.reader as reader
    import twin.log.writer as writer
    from twin.log import LogFormatError

    rows = _rows(20)
    with monkeypatch.context() as m:
        m.setattr(writer, "LOG_FORMAT", "4")
        with RunLogger(tmp_path / "f4.mcap", {}) as log:
            log.write_block(rows)
    old = read_run(tmp_path / "f4.mcap")
    assert old.metadata["scenario"]["log_format"] == "4" and old.resolution is None
    np.testing.assert_array_equal(old.rows().view(np.uint64), rows.view(np.uint64))
    with RunLogger(tmp_path / "f5.mcap", {}, resolution=RES) as log:
        log.write_block(rows)
    monkeypatch.setattr(reader, "READ_FORMATS", ("2", "3", "4"))
    with pytest.raises(LogFormatError, match=r"f5\.mcap: log format 5; this version of twin "
                                             r"reads log format 2, 3 or 4 only"):
        read_run(tmp_path / "f5.mcap")
