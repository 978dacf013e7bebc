"""The kernels are plain Python: with numba's JIT off (``NUMBA_DISABLE_JIT=1``) they give
the same results.  Run in subprocesses (numba reads the switch at import)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from twin import scenarios
from twin.log import read_run
from twin.log.ticks import TELEOP_LAYOUT
from twin.teleop.loop import TeleopLoop

ROOT = Path(__file__).resolve().parent.parent
CASE = ("contact", ["approach=0.1", "hold=0.05"], 0.2)  # reaches the table within 0.2 s

_SCRIPT = """
import sys, numpy as np
from twin import scenarios
from twin.teleop.loop import TeleopLoop
name, sets, duration = {case!r}
cfg, script, push = scenarios.get(name).build(scenarios.parameters(name, sets, duration))
from twin.log import RunLogger
loop = TeleopLoop(cfg, script, push)
with RunLogger(sys.argv[1] + ".mcap") as log:  # its blocks handed over from the kernel
    np.save(sys.argv[1], loop.run(200, log))
"""


def _env():
    return dict(os.environ, NUMBA_DISABLE_JIT="1")


def test_the_loop_without_jit_gives_the_same_rows(tmp_path):
    """Four blocks in one call, handed to the log by the kernel's code run as Python
    (twin._ccall's ctypes calls; the first surely, the others where the slow Python writer
    was done with the one before, else by write_block): the rows and the log of the
    compiled loop."""
    out = tmp_path / "rows.npy"
    subprocess.run([sys.executable, "-c", _SCRIPT.format(case=CASE), str(out)], check=True,
                   env=_env(), cwd=ROOT)
    name, sets, duration = CASE
    cfg, script, push = scenarios.get(name).build(scenarios.parameters(name, sets, duration))
    loop = TeleopLoop(cfg, script, push)
    rows = np.concatenate([loop.run(50).copy() for _ in range(4)])
    timing = TELEOP_LAYOUT.column("/loop/timing", "controller_s")  # wall clock: differs
    keep = np.arange(TELEOP_LAYOUT.width) != timing
    np.testing.assert_array_equal(np.load(out)[:, keep], rows[:, keep])
    np.testing.assert_array_equal(read_run(str(out) + ".mcap").rows()[:, keep], rows[:, keep])


def test_kernel_unit_tests_pass_without_jit():
    """The device models' and the arm's own tests, with every kernel run as Python."""
    files = ["tests/test_hardware.py", "tests/test_crs_a465.py"]
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                        *files], env=_env(), cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]


def test_every_module_with_cached_kernels_keys_the_cache():
    # The cache directory is named by a hash of the sources kernels are compiled from; a
    # module with kernels (or read by one) left out of it would leave stale machine code.
    import ast

    from twin import _jit

    pkg = ROOT / "twin"
    for path in sorted(pkg.rglob("*.py")):
        tree = ast.parse(path.read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                 and n.module in ("twin._jit", "_jit") for a in n.names}
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        rel = path.relative_to(pkg)
        if "njit" in names:
            assert _jit._compiled_in(rel), f"{rel} defines cached kernels but is not hashed"
        if rel.as_posix() == "teleop/kernel.py":
            for m in mods:  # every module the loop kernel imports from is hashed
                if m.startswith("twin."):
                    dep = Path(*m.split(".")[1:])
                    dep = dep.with_suffix(".py") if (pkg / dep.with_suffix(".py")).exists() \
                        else dep / "__init__.py"
                    assert _jit._compiled_in(dep), f"{dep} is read by the loop kernel"
    assert not _jit._compiled_in(Path("report/plots.py"))


_CODEC_SCRIPT = """
import sys, numpy as np
sys.path.insert(0, "tests")
from test_log import L, odd_rows, quantized_rows
from twin.log import codec
rows = np.concatenate([odd_rows(100, 1), quantized_rows(100, 2)])
rows[170, L.column("/slave/wrench", "force")] = 0.1  # FIXED planned on 100-149, then not exact
enc = codec.BlockEncoder(L, search_every=2)
np.save(sys.argv[1], np.concatenate([enc.encode(rows[s:s + 50]) for s in range(0, 200, 50)]))
"""


def test_the_log_codec_without_jit_writes_the_same_bytes(tmp_path):
    """The writer's kernels (twin.log._kernels: predictor costs, FIXED scales and their
    fallback, residual planes) as Python give the same blocks, byte for byte."""
    out = tmp_path / "blocks.npy"
    runs = []
    for env in (_env(), dict(os.environ, NUMBA_DISABLE_JIT="0")):
        subprocess.run([sys.executable, "-c", _CODEC_SCRIPT, str(out)], check=True, env=env,
                       cwd=ROOT)
        runs.append(np.load(out))
    np.testing.assert_array_equal(runs[0], runs[1])
