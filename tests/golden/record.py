"""Record the golden logs of the parity test (tests/test_parity.py).

Each case runs a scenario for 2 s through ``twin run``'s own code path and stores every
numeric field of every topic at its full logged rate, plus the events, in
``tests/golden/CASE.npz``.  The goldens were recorded from main before the compiled loop
replaced the Python one (commit 563e1c4); re-record only when a change of behaviour is
intended, and say in the commit which topics changed and why.

    python tests/golden/record.py [CASE ...]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent

#: (scenario, --set overrides).  Phases are shortened so that 2 s hold the behaviour that
#: matters: a push per axis starts within 2 s, the contact case reaches the table and leaves.
CASES = {
    "idle": ("idle", ["duration=2.0"]),
    "free-motion-none": ("free-motion", ["duration=2.0"]),
    "free-motion-sigmoid": ("free-motion", ["duration=2.0", "smoothing=sigmoid"]),
    "force-feedback": ("force-feedback", ["duration=2.0", "ramp=0.3", "hold=0.2", "rest=0.1"]),
    "contact": ("contact", ["duration=2.0", "approach=0.8", "hold=0.3"]),
}


def log_arrays(path) -> dict[str, np.ndarray]:
    """``{"TOPIC|FIELD": array}`` of every numeric series of a run log, plus ``/tf`` frames
    (``/tf|PARENT>CHILD|translation`` ...) and ``events`` (JSON text)."""
    from twin.log import read_run

    run = read_run(path)
    out: dict[str, np.ndarray] = {}
    for topic in run.topics:
        if topic == "/events":
            continue
        if topic == "/tf":
            for parent, child in (("world", "master_base"), ("world", "slave_base"),
                                  ("master_base", "stylus"), ("slave_base", "tool")):
                for key, v in run.tf_series(parent, child).items():
                    out[f"/tf|{parent}>{child}|{key}"] = v
            continue
        for key, v in run.series(topic).items():
            out[f"{topic}|{key}"] = np.asarray(v)
    out["events"] = np.array(json.dumps(run.events()))
    return out


def run_case(name: str, out_dir: Path) -> Path:
    from twin import scenarios
    from twin.teleop.run import run_scenario

    scenario, sets = CASES[name]
    params = scenarios.parameters(scenario, sets)
    summary = run_scenario(scenario, params, out_dir / name, progress=False)
    return Path(summary["log"])


def main(names: list[str]) -> None:
    for name in names or list(CASES):
        with tempfile.TemporaryDirectory() as tmp:
            arrays = log_arrays(run_case(name, Path(tmp)))
        np.savez_compressed(HERE / f"{name}.npz", **arrays)
        print(f"{name}: {len(arrays)} arrays -> {HERE / (name + '.npz')}")


if __name__ == "__main__":
    main(sys.argv[1:])
