"""twin study delay: the grid, the rows, the table and plots (from a stub runner), the
command's bad input, the direct loop's delay margin, and one real cell."""

import argparse
import json
import math

import pytest

from twin import cli
from twin.study import delay as D
from twin.study.stability import DEFAULTS, direct_delay_margin, stylus_mass


def test_the_grid_is_the_specs():
    grid = D.cells()
    assert len(grid) == 2 * 3 * 6 * 2 * 2 == 144
    keys = {tuple(c[k] for k in D.CELL_KEYS) for c in grid}
    assert len(keys) == 144
    assert {c["delay_ms"] for c in grid} == {0, 10, 50, 100, 250, 500}
    assert {c["loss"] for c in grid} == {0, 0.1} and {c["jitter_ms"] for c in grid} == {0, 5}
    assert {c["scenario"] for c in grid} == {"contact", "free-motion"}
    assert {c["architecture"] for c in grid} == {"direct", "wave", "tdpa"}
    free = next(c for c in grid if c["scenario"] == "free-motion" and c["delay_ms"] == 250)
    assert "feedback=true" in D.overrides(free) and "delay_ms=250" in D.overrides(free)
    contact = next(c for c in grid if c["scenario"] == "contact")
    assert not any(s.startswith("feedback") for s in D.overrides(contact))


def stub(cell, duration, extra=()):
    """Direct goes unstable (and active) from 50 ms; the others pay in transparency."""
    bad = cell["architecture"] == "direct" and cell["delay_ms"] >= 50
    contact = cell["scenario"] == "contact"
    return {"status": "completed", "error": None, "network": {
        "architecture": cell["architecture"], "delay_ms": cell["delay_ms"],
        "stable": not bad, "passive": not bad, "energy_min_J": -0.5 if bad else 0.0,
        "position_rms_m": 1e-3 * (1 + cell["delay_ms"]), "position_lag_s":
        cell["delay_ms"] / 2e3, "force_error_rms_N": 0.1 + cell["loss"],
        "oscillation_amplitude": {"force_N": 5.0 if bad else 0.05, "master_position_m": 0.0},
        "transparency": 1.0 / (1 + cell["delay_ms"] / 100) if contact else None,
        "stiffness_perceived_N_m": None, "stiffness_environment_N_m": None}}


def args_for(tmp_path, **kw):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    D.add_parser(sub)
    argv = ["study", "delay", "--out", str(tmp_path / "out"), "--quiet"]
    for k, v in kw.items():
        argv += [f"--{k}", str(v)]
    return p.parse_args(argv)


def test_rows_table_and_plots_from_a_stub(tmp_path, capsys):
    assert D.run(args_for(tmp_path), runner=stub) == 0
    out = tmp_path / "out"
    rows = json.loads((out / "study.json").read_text())
    assert len(rows) == 144
    assert [tuple(r[k] for k in D.CELL_KEYS) for r in rows] == \
        [tuple(c[k] for k in D.CELL_KEYS) for c in D.cells()]
    for r in rows:
        assert set(D.CELL_KEYS) | set(D.MEASURE_KEYS) | {"status", "error", "wall_s"} <= set(r)
        assert r["stable"] == (stub(r, None)["network"]["stable"])
    md = (out / "study.md").read_text()
    # the summary: direct stable up to 10 ms, first unstable at 50; wave to the end
    assert "| contact | direct | 10 | 50 | 10 | 50 |" in md
    assert "| free-motion | wave | 500 | - | 500 | - |" in md
    assert md.count("\n| direct | 250 | 0.1 | 5 | **no** | **no** | -500 |") == 2
    page = (out / "study.html").read_text()
    assert page.count("Plotly.newPlot") == 3 and "<script src" not in page
    fig = D.figure(rows, "direct")
    stable = next(t for t in fig.data if t.name == "contact: stable")
    assert list(stable.y) == [1, 1, 0, 0, 0, 0] and list(stable.x)[2] == "50"
    tr = next(t for t in fig.data if t.name == "contact, loss 0, jitter 0 ms"
              and t.yaxis == "y5")
    assert tr.y[-1] == pytest.approx(1 / 6)
    assert "144 cells" in capsys.readouterr().out


def test_a_json_file_elsewhere(tmp_path):
    target = tmp_path / "rows.json"
    assert D.run(args_for(tmp_path, json=target, architectures="wave", delays="0,100",
                          scenarios="contact"), runner=stub) == 0
    rows = json.loads(target.read_text())
    assert [(r["architecture"], r["delay_ms"]) for r in rows] == [("wave", 0)] * 4 + \
        [("wave", 100)] * 4
    assert not (tmp_path / "out" / "study.json").exists()


@pytest.mark.parametrize("argv, names", [
    (["--architectures", "direct,foo"], "--architectures"),
    (["--delays", "0,-10"], "--delays"),
    (["--loss", "1.5"], "--loss"),
    (["--jitter", "x"], "--jitter"),
    (["--workers", "0"], "--workers"),
    (["--duration", "0"], "--duration"),
    (["--scenarios", "idle"], "--scenarios"),
])
def test_bad_input_is_one_line_and_exit_2(argv, names, tmp_path, capsys):
    code = cli.main(["study", "delay", "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and names in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_delay_margin_of_a_case_solved_by_hand():
    # m = 1 kg, c = 3 N s/m, k = 0, G = 20 N/m: |(-w^2) + 3 j w| = 20 at w = 4 rad/s
    # (a 3-4-5 triangle: 16^2 + 12^2 = 20^2); margin = atan(12/16) rad, T* = that / 4
    r = direct_delay_margin(k_env_N_m=20.0, force_scale=1.0, mass_kg=1.0,
                            damping_N_s_m=3.0, stiffness_N_m=0.0)
    assert r["crossover_rad_s"] == pytest.approx(4.0, rel=1e-12)
    assert r["phase_margin_rad"] == pytest.approx(math.atan(0.75), rel=1e-12)
    assert r["delay_margin_s"] == pytest.approx(math.atan(0.75) / 4.0, rel=1e-12)


def test_the_margin_is_where_the_loop_has_a_pole_on_the_imaginary_axis():
    r = direct_delay_margin()
    m, c, k, G, w, T = (r["mass_kg"], r["damping_N_s_m"], r["stiffness_N_m"], r["gain_N_m"],
                        r["crossover_rad_s"], r["delay_margin_s"])
    s = 1j * w
    assert abs(m * s * s + c * s + k + G * complex(math.cos(-w * T), math.sin(-w * T))) \
        < 1e-9 * G


def test_the_margin_shrinks_as_the_gain_grows_and_small_gain_is_stable():
    margins = [direct_delay_margin(k_env_N_m=k)["delay_margin_s"]
               for k in (2e4, 5e4, 1e5, 2e5)]
    assert all(a > b for a, b in zip(margins, margins[1:], strict=False))
    # below min |k - m w^2 + j c w| there is no crossover: stable at every delay
    weak = direct_delay_margin(k_env_N_m=1.0, force_scale=1.0)
    assert weak["small_gain"] and weak["delay_margin_s"] == math.inf
    # G < k is not enough with light damping: the resonance still crosses
    light = direct_delay_margin(k_env_N_m=200.0, force_scale=1.0)
    assert not light["small_gain"] and math.isfinite(light["delay_margin_s"])


def test_the_stylus_mass_is_the_models():
    assert stylus_mass(1) == pytest.approx(DEFAULTS["stylus_mass_kg"], abs=5e-4)


def _has_network_parameters():
    from twin import scenarios

    try:
        return "architecture" in scenarios.parameters("contact")
    except Exception:  # noqa: BLE001
        return False


@pytest.mark.skipif(not _has_network_parameters(),
                    reason="the network parameters (issue 11's kernel) are not in "
                           "twin.scenarios yet")
def test_one_real_cell_has_finite_measures():
    cell = {"scenario": "contact", "architecture": "direct", "delay_ms": 0.0, "loss": 0.0,
            "jitter_ms": 0.0}
    res = D.run_cell(cell, 1.0)
    assert res["status"] == "completed", res["error"]
    row = D.make_row(cell, res, 0.0)
    for k in ("energy_min_J", "position_rms_m", "force_error_rms_N"):
        assert row[k] is not None and math.isfinite(row[k]), k
    assert row["stable"] is True and row["passive"] is True
    assert row["transparency"] is None  # 1 s: the tool is still far above the table
