"""The `twin` command: `twin check` reports every self-check and exits 0 only if all pass."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from twin import check, cli


def test_twin_check_passes_and_prints_one_line_per_check(capsys, tmp_path):
    out_json = tmp_path / "check.json"
    assert cli.main(["check", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out.splitlines()
    checks = [line for line in out if line.startswith(("  ok", "  FAIL"))]
    report = json.loads(out_json.read_text())
    assert len(checks) == len(report["checks"]) >= 25
    assert report["failed"] == 0 and all(c["ok"] for c in report["checks"])
    assert any(c["name"].startswith("model: ") for c in report["checks"])
    assert all(line.startswith("  ok") for line in checks)
    assert out[-1] == f"{len(checks)} passed, 0 failed"


def test_twin_check_without_models_skips_the_simulator(capsys):
    assert cli.main(["check", "--no-models"]) == 0
    assert "model: " not in capsys.readouterr().out


def test_twin_check_json_into_a_missing_directory_is_a_usage_error(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli.main(["check", "--json", str(tmp_path / "nodir" / "x.json")])
    assert exc.value.code == 2
    assert "--json: directory" in capsys.readouterr().err


def test_twin_check_exit_code_reflects_failures(monkeypatch, capsys):
    bad = check.Check("deliberately failing", 1.0, 0.5)
    monkeypatch.setattr(check, "run", lambda seed=0, models=True: [bad])
    assert cli.main(["check"]) == 1
    assert "FAIL deliberately failing" in capsys.readouterr().out


def test_console_script_usage_errors_exit_nonzero():
    r = subprocess.run([sys.executable, "-m", "twin.cli", "nosuch"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "invalid choice: 'nosuch'" in r.stderr
    r = subprocess.run([sys.executable, "-m", "twin.cli"], capture_output=True, text=True)
    assert r.returncode == 2


@pytest.mark.parametrize("argv", [["--help"], ["run", "--list"], ["design", "--help"],
                                  ["sweep", "--help"]])
def test_start_up_imports_no_simulator_compiler_or_plotting(argv):
    # twin --help and twin run --list must stay well under a second: numba alone costs ~0.4 s
    code = ("import sys, runpy; sys.argv = ['twin'] + " + repr(argv) + "\n"
            "try:\n    runpy.run_module('twin.cli', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "heavy = sorted(m for m in ('numba', 'mujoco', 'matplotlib', 'ray', 'pyarrow')\n"
            "               if m in sys.modules)\n"
            "print('HEAVY', heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1], check=True).stdout
    assert "HEAVY []" in out, out[-300:]
