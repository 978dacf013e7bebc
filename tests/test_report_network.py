"""The report's network section (issue 11) on synthetic logs with a known spring contact.

The synthetic run: the master, mapped into {0}, sways along x and goes down along z (after a
rest) at a constant speed into a table; the slave follows it a one-way delay T later, through its PD
(stiffness K_PD) in series with the table (K_ENV), so the tool sinks C = K_PD / (K_PD +
K_ENV) of the command's depth; the sensed force comes back to the master another T later.
On the ramp the displayed force against the master's penetration is then a line of slope
C K_ENV (the delay shifts it, not tilts it), the sensed force against the slave's one of
slope K_ENV: transparency C.  The energy columns are a sine of known minimum.
"""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pytest

from twin.controllers.mapping import TeleopMap
from twin.log import RunLogger
from twin.log.ticks import TELEOP_LAYOUT, TickLayout
from twin.report import build_report
from twin.report import network as net

DT, DURATION = 0.001, 3.0
T = 0.05  # s, one way (delay_ms 100 round trip)
SCALE = 0.5  # slave m per master m: the map's scale must be applied
SPEED = 0.02  # m/s, the mapped master's descent, after STILL s at rest
STILL = 0.5
DEPTH0 = 0.04  # m, the table top below the ready tool point
K_PD, K_ENV = 30e3, 10e3  # N/m
C = K_PD / (K_PD + K_ENV)
SWAY = 0.02  # m, amplitude of the mapped master's x motion (0.5 Hz)
TABLE = float(TeleopMap(SCALE).T_slave_ready[2, 3]) - DEPTH0  # m, the table top in {0}
PARAMS = {"table_height": TABLE, "duration": DURATION, "seed": 0, "approach": 1.0, "hold": 1.0,
          "press_depth": 0.0, "force_scale": 0.023, "position_scale": SCALE, "architecture": "wave",
          "delay_ms": 2e3 * T, "jitter_ms": 0.0, "loss": 0.0, "wave_b": 40.0}


def _quat_identity(rows, layout, topic):
    rows[:, layout.column(topic, "pose.orientation") + 3] = 1.0


def synthetic_rows(energy_amplitude: float, table: float = TABLE) -> tuple[np.ndarray, dict]:
    """Rows in TELEOP_LAYOUT of the run of the module docstring (the table top at
    ``table`` m in {0}), and its truth."""
    L = TELEOP_LAYOUT
    n = round(DURATION / DT) + 1
    t = np.arange(n) * DT
    rows = np.zeros((n, L.width))
    rows[:, 0] = t
    tm = TeleopMap(SCALE)
    ready, h = tm.T_slave_ready[:3, 3], table

    def mapped(tt):  # the mapped master at times tt (held at its start before 0)
        tt = np.maximum(tt, 0.0)
        p = np.tile(ready, (len(tt), 1))
        p[:, 0] += SWAY * np.sin(np.pi * tt)
        p[:, 2] -= SPEED * np.maximum(tt - STILL, 0.0)
        return p

    pm = mapped(t)
    p_B = tm.T_master_home[:3, 3] + (pm - ready) @ tm.R_map / SCALE  # R_map^T applied
    cmd = mapped(t - T)
    pen_cmd = np.maximum(h - cmd[:, 2], 0.0)
    ps = cmd.copy()
    ps[:, 2] = np.where(pen_cmd > 0, h - C * pen_cmd, cmd[:, 2])
    f_env = K_ENV * np.maximum(h - ps[:, 2], 0.0)  # on the tool, along +z0
    f_back = np.interp(t - T, t, f_env, left=0.0)  # arrives at the master T later
    for topic in ("/master/pose", "/master/stylus"):
        rows[:, L.column(topic, "pose.position"):][:, :3] = p_B
    for topic, p in (("/slave/pose", ps), ("/slave/pose_cmd", cmd), ("/slave/pose_ref", cmd)):
        rows[:, L.column(topic, "pose.position"):][:, :3] = p
    for topic in ("/master/pose", "/master/stylus", "/slave/pose", "/slave/pose_cmd",
                  "/slave/pose_ref"):
        _quat_identity(rows, L, topic)
    f_m, f_s = np.zeros((n, 3)), np.zeros((n, 3))
    f_m[:, 2], f_s[:, 2] = -f_back, -f_env
    f_m[:, 0] = 0.3 * np.sin(np.pi * t)  # some error on x too
    col = L.column
    rows[:, col("/network", "master_wrench"):][:, :3] = f_m
    rows[:, col("/network", "slave_wrench"):][:, :3] = f_s
    E = -energy_amplitude * np.sin(2 * np.pi * t / DURATION)  # min at t = 0.75 s
    int_pm = 0.01 * t
    rows[:, col("/network", "energy"):][:, :3] = np.c_[E, int_pm, int_pm - E]
    rows[:, col("/network", "dissipated"):][:, :2] = np.c_[1e-3 * t, 2e-3 * t]
    age = np.c_[T + DT * (np.arange(n) % 4), np.full(n, T)]
    age[t < T] = np.nan
    rows[:, col("/network", "age"):][:, :2] = age
    arrived = (np.arange(n) % 4 == 0) & (t >= T)
    rows[:, col("/network", "arrived"):][:, :2] = arrived[:, None]
    rows[:, col("/slave/wrench", "force") + 2] = f_env  # sensor z along -z0 at the ready pose
    rows[:, col("/master/wrench_cmd", "force") + 1] = 0.023 * f_back
    truth = {"f_m": f_m, "f_s": f_s, "E_min": -energy_amplitude, "n_arrived": int(arrived.sum())}
    return rows, truth


def write_log(path, rows, params, layout=TELEOP_LAYOUT):
    meta = {"scenario": "contact", "seed": 0, "parameters": params}
    with RunLogger(path, meta, layout=layout) as log:
        for s in range(0, len(rows), 100):
            log.write_block(rows[s:s + 100])
    return path


def figures(page: str) -> list[dict]:
    """Every plotly figure of a report page, in page order."""
    return [json.loads(s) for s in re.findall(r"var f=(\{.*?\});Plotly\.newPlot", page)]


def _array(v) -> np.ndarray:
    """A plotly JSON array: a list, or a base64 typed array."""
    if isinstance(v, dict):
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"]))
    return np.asarray(v, float)


def _title(fig):
    return fig["layout"]["title"]["text"]


@pytest.fixture(scope="module")
def passive_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("net_passive")
    rows, truth = synthetic_rows(0.5 * net.ENERGY_TOL_J)
    m = build_report(write_log(d / "contact.mcap", rows, PARAMS), d / "report")
    return m, (d / "report" / "report.html").read_text(encoding="utf-8"), truth


def test_network_measures_of_the_spring_contact(passive_report):
    m, _, truth = passive_report
    nm = m["network"]
    assert nm["architecture"] == "wave" and nm["delay_ms"] == 100.0
    assert nm["energy_min_J"] == pytest.approx(truth["E_min"], rel=1e-9)
    assert nm["passive"] is True
    assert nm["stiffness_environment_N_m"] == pytest.approx(K_ENV, rel=1e-6)
    assert nm["stiffness_perceived_N_m"] == pytest.approx(C * K_ENV, rel=1e-6)
    assert nm["transparency"] == pytest.approx(C, rel=1e-6)
    k0 = np.flatnonzero(truth["f_s"][:, 2])[0]  # after the tare (F_s exactly 0 before)
    df = (truth["f_m"] - truth["f_s"])[k0:]
    assert nm["force_error_rms_N"] == pytest.approx(math.sqrt(np.mean(np.sum(df**2, 1))))
    assert nm["dissipated_J"] == pytest.approx([1e-3 * DURATION, 2e-3 * DURATION])
    assert nm["packets_arrived"] == [truth["n_arrived"]] * 2
    assert nm["age_max_s"] == pytest.approx([T + 3 * DT, T])


def test_network_section_figures_and_table(passive_report):
    m, page, truth = passive_report
    assert "<h2>Network: wave, round trip 100 ms</h2>" in page
    nm = m["network"]
    assert f"<td>{truth['E_min'] * 1e3:.3f} mJ</td>" in page
    assert f"<td>{K_ENV / 1e3:.1f} kN/m</td>" in page
    assert f"<td>{C * K_ENV / 1e3:.1f} kN/m</td>" in page
    assert f"<td>{C:.3f}</td>" in page
    figs = {_title(f).split(":")[0]: f for f in figures(page)}
    energy = figs["Network energy"]
    assert _title(energy).startswith(f"Network energy: passive: min E = "
                                     f"{truth['E_min'] * 1e3:.3f} mJ")
    names = [tr["name"] for tr in energy["data"]]
    assert any(n.startswith("E = int P_m - int P_s") for n in names)
    assert any(n.startswith("int P_m") for n in names) and any(n.startswith("int P_s")
                                                               for n in names)
    assert sum("passivity controller" in n for n in names) == 2
    tol = [s for s in energy["layout"]["shapes"] if s.get("line", {}).get("dash") == "dot"]
    assert [s["y0"] for s in tol] == [pytest.approx(-net.ENERGY_TOL_J * 1e3)]
    tr = next(f for k, f in figs.items() if k.startswith("Transparency"))
    assert f"{C:.3f}" in _title(tr)
    fits = [d for d in tr["data"] if d["name"].startswith("fitted")]
    assert [d["name"] for d in fits] == [f"fitted perceived stiffness: {C * K_ENV / 1e3:.1f} kN/m",
                                         f"fitted environment stiffness: {K_ENV / 1e3:.1f} kN/m"]
    sensed = next(d for d in tr["data"] if d["name"].startswith("sensed"))
    pen = _array(sensed["x"]) * 1e-3  # drawn over the contact only: above 2 N at the slave
    assert pen.min() == pytest.approx(2.0 / K_ENV, abs=SPEED * C * DT)
    track = figs["Position tracking through the network (slave base {0})"]
    names = [d["name"] for d in track["data"]]
    assert {"packet age at the master", "packet age at the slave"} <= set(names)
    assert sum(n.startswith("master mapped") for n in names) == 3
    force = figs["Force tracking"]
    assert len([d for d in force["data"] if d["name"].startswith("master F_m")]) == 3
    assert nm["position_rms_m"] > 0  # the slave is behind: the error is seen


def test_active_run_says_not_passive(tmp_path):
    rows, truth = synthetic_rows(0.01)  # 10 mJ generated
    m = build_report(write_log(tmp_path / "c.mcap", rows, PARAMS), tmp_path / "r")
    assert m["network"]["passive"] is False
    page = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    energy = next(f for f in figures(page) if _title(f).startswith("Network energy"))
    assert _title(energy).startswith("Network energy: NOT passive: min E = -10.000 mJ")
    assert "<tr><th>passive (E &gt;= -tolerance)</th><td>no</td></tr>" in page


def test_no_section_for_an_old_log_or_the_ideal_channel(tmp_path):
    """A log without /network (written before the topic), and a direct run through the ideal
    channel, report as before: no network entry, no network section."""
    rows, _ = synthetic_rows(0.01)
    old = TickLayout(tuple(tl for tl in TELEOP_LAYOUT.topics if tl.topic != "/network"))
    keep = [0] + [c for tl in old.topics for name, w in tl.fields
                  for c in range(TELEOP_LAYOUT.column(tl.topic, name),
                                 TELEOP_LAYOUT.column(tl.topic, name) + w)]
    ideal = {**PARAMS, "architecture": "direct", "delay_ms": 0.0, "send_period_ms": 1.0}
    for name, r, layout, params in (("old", rows[:, keep], old, PARAMS),
                                    ("ideal", rows, TELEOP_LAYOUT, ideal)):
        m = build_report(write_log(tmp_path / f"{name}.mcap", r, params, layout),
                         tmp_path / name)
        assert "network" not in m, name
        page = (tmp_path / name / "report.html").read_text(encoding="utf-8")
        assert "Network" not in page, name
        assert "contact" in m  # the rest of the report is there
    slow = {**ideal, "send_period_ms": 4.0}  # a slower send period is a channel
    assert net.compute(_run(tmp_path, rows, slow), slow) is not None


def _run(tmp_path, rows, params):
    from twin.log import read_run

    return read_run(write_log(tmp_path / "slow.mcap", rows, params))


def test_lag_is_the_delay_in_free_motion():
    """Without the table in reach the slave is the master T later: lag T, to the tick (in
    contact the table, not the delay, holds the tool back, which biases any shift)."""
    from twin.log import Run

    params = {**PARAMS, "table_height": 0.05}
    rows, _ = synthetic_rows(0.0, table=0.05)
    run = Run.from_rows(rows, {"scenario": {"scenario": "contact", "parameters": params}})
    m, _ = net.compute(run, params, "contact")
    assert m["position_lag_s"] == pytest.approx(T, abs=1e-9)
    assert m["transparency"] is None and m["force_error_rms_N"] is None  # no contact


def test_master_mapping_is_the_teleop_map():
    rng = np.random.default_rng(0)
    tm = TeleopMap(SCALE)
    for _ in range(5):
        T_B = tm.T_master_home.copy()
        T_B[:3, 3] += rng.normal(scale=0.05, size=3)
        got = net.mapped_master_position(T_B[:3, 3][None], SCALE)[0]
        assert got == pytest.approx(tm.master_to_slave(T_B)[:3, 3], abs=1e-12)


def test_position_scale_default_is_the_loops():
    from twin.teleop.loop import LoopConfig

    assert net.POSITION_SCALE_DEFAULT == LoopConfig.position_scale
