"""Every package's flat public API: each ``__all__`` name resolves, and no name is listed
twice."""

import importlib

import pytest

PACKAGES = ["twin.kinematics", "twin.hardware", "twin.controllers", "twin.sim", "twin.teleop",
            "twin.log", "twin.scenarios", "twin.design", "twin.report", "twin.render",
            "twin.env"]


@pytest.mark.parametrize("name", PACKAGES)
def test_every_public_name_resolves(name):
    mod = importlib.import_module(name)
    names = list(mod.__all__)
    assert len(names) == len(set(names)), "a name is listed twice"
    missing = [n for n in names if not hasattr(mod, n)]
    assert not missing, f"{name}.__all__ lists names it does not define: {missing}"
