"""Property tests of the inputs' validation (docs/errors.md): scenario parameters from
arbitrary ``--set`` strings and model files mutated at random each end in their documented
error class (``ParamError``, ``ModelError``: bad input, exit 2 / runtime failure, exit 1) or
a valid result, never another exception.  Nothing here runs the simulation loop."""

from __future__ import annotations

import math
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from twin import cli, scenarios
from twin.scenarios import ParamError
from twin.sim.models import ModelError, load_model

MODELS = Path(__file__).resolve().parents[1] / "models"
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

NAMES = sorted(scenarios.SCENARIOS)
KEYS = sorted({k for sc in scenarios.SCENARIOS.values() for k in sc.schema})
VALUES = st.one_of(
    st.text(max_size=30),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "-0", "0x10", "1_000", "true", "no", "",
                     " 1 ", "sigmoid", "none", "1" * 5000]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-2**70, max_value=2**70).map(str),
)


def _check_params(p, sc):
    # every key, but an optional one (a direction's own channel setting) only when given
    assert {k for k in sc.schema if not sc.schema[k].optional} <= set(p) <= set(sc.schema)
    for k, v in p.items():
        spec = sc.schema[k]
        assert isinstance(v, spec.type)
        if isinstance(v, float):
            assert math.isfinite(v)
        if spec.lo is not None and not isinstance(v, str):
            assert spec.lo <= v <= spec.hi


@FAST
@given(name=st.one_of(st.sampled_from(NAMES), st.text(max_size=12)),
       items=st.lists(st.tuples(st.one_of(st.sampled_from(KEYS), st.text(max_size=10)),
                                st.sampled_from(["=", "", "=="]), VALUES), max_size=4))
def test_set_overrides_end_in_a_param_error_or_valid_parameters(name, items):
    overrides = [f"{k}{sep}{v}" for k, sep, v in items]
    try:
        p = scenarios.parameters(name, overrides)
    except ParamError as exc:
        code, msg = cli.classify(exc)
        assert code == 2 and "\n" not in msg and msg
        return
    _check_params(p, scenarios.get(name))


@FAST
@given(text=st.text(max_size=40), duration=st.one_of(st.none(), st.floats()),
       seed=st.one_of(st.none(), st.integers()))
def test_any_single_set_string(text, duration, seed):
    try:
        p = scenarios.parameters("free-motion", [text], duration, seed)
    except ParamError:
        return
    _check_params(p, scenarios.get("free-motion"))


# -- mutated models ---------------------------------------------------------------------------
SOURCES = {name: (MODELS / f"{name}.xml").read_text() for name in ("haptic6dof", "crs_a465")}
BAD_NUMBERS = ["nan", "NaN", "inf", "-inf", "-1", "-1e9", "0", "1e300", "-0.5 nan 2"]


def _elements(root):
    return [(parent, child) for parent in root.iter() for child in parent]


@st.composite
def mutated_xml(draw):
    name = draw(st.sampled_from(sorted(SOURCES)))
    root = ET.fromstring(SOURCES[name])
    pairs = _elements(root)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delete", "value", "attribute"]))
        parent, child = pairs[draw(st.integers(0, len(pairs) - 1))]
        if kind == "delete":
            if child in list(parent):
                parent.remove(child)
        elif kind == "value" and child.attrib:
            attr = draw(st.sampled_from(sorted(child.attrib)))
            child.set(attr, draw(st.sampled_from(BAD_NUMBERS)))
        else:
            attr = draw(st.sampled_from(["mass", "damping", "armature", "size", "pos",
                                         "diaginertia", "gear", "ctrlrange", "range"]))
            child.set(attr, draw(st.sampled_from(BAD_NUMBERS)))
    text = ET.tostring(root, encoding="unicode")
    if draw(st.booleans()) and draw(st.integers(0, 4)) == 0:
        text = text[: draw(st.integers(0, len(text)))]  # truncated
    return name, text


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=mutated_xml())
def test_mutated_models_end_in_a_model_error_or_a_valid_model(case):
    name, text = case
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"{name}.xml"
        p.write_text(text)
        try:
            m = load_model(p)
        except ModelError as exc:
            code, msg = cli.classify(exc)
            assert code == 1 and "\n" not in msg and str(p) in msg
            return
    assert isinstance(m, mujoco.MjModel)
    # What validation lets through is physically meaningful.
    assert all(math.isfinite(x) and x >= 0 for x in m.body_mass)
    for i in range(1, m.nbody):
        if m.body_mass[i] > 0:
            assert (m.body_inertia[i] > 0).all()
