"""The Foxglove layout of a run (``docs/foxglove/twin-layout.json``), written from code.

A 3D panel (both robots from ``/scene`` on the body frames of ``/tf``, the force arrows of
``/forces``, the commanded and actual tool poses) beside plots of the slave's commanded,
reference and actual tool position per axis (``/slave/pose_cmd``, ``/slave/pose_ref``,
``/slave/pose``), the master's seven drive currents (``/master/motors``), the forces
(``/slave/wrench``, ``/master/wrench_cmd``) and the ``/events`` log.  Foxglove's layout
file format (what "Import from file..." in the Layouts menu reads): ``configById`` (panel
id -> config), ``layout`` (the panels' mosaic tree).  Regenerate with
``python -m twin.live.layout`` (a test checks the committed file is this module's).
"""

from __future__ import annotations

import json
from pathlib import Path

from twin.log.ticks import MASTER_JOINTS

__all__ = ["layout", "topics", "LAYOUT_FILE"]

LAYOUT_FILE = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "twin-layout.json"

_PLOT = {"showLegend": True, "legendDisplay": "top", "showXAxisLabels": True,
         "showYAxisLabels": True, "isSynced": True, "xAxisVal": "timestamp",
         "sidebarDimension": 240}


def _series(value: str, label: str) -> dict:
    return {"value": value, "label": label, "enabled": True, "timestampMethod": "receiveTime"}


def _pose_plot(axis: str) -> dict:
    return {**_PLOT, "title": f"slave tool {axis} (m): commanded, reference, actual",
            "paths": [_series(f"/slave/pose_cmd.pose.position.{axis}", f"{axis} commanded"),
                      _series(f"/slave/pose_ref.pose.position.{axis}", f"{axis} reference"),
                      _series(f"/slave/pose.pose.position.{axis}", f"{axis} actual")]}


def layout() -> dict:
    """The layout as a dict (JSON-ready)."""
    three_d = {
        "followMode": "follow-pose", "followTf": "world",
        # the scene's statistic (models/scene.xml: centre -0.35 0 0.6, extent 1.2 m)
        "cameraState": {"perspective": True, "distance": 2.4, "phi": 60, "thetaOffset": 135,
                        "targetOffset": [-0.35, 0, 0.6], "target": [0, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01,
                        "far": 100},
        "scene": {"enableStats": False, "transforms": {"showLabel": False, "axisScale": 0.3}},
        "transforms": {},
        "topics": {"/scene": {"visible": True}, "/forces": {"visible": True},
                   "/slave/pose_cmd": {"visible": True, "type": "axis", "axisScale": 0.6},
                   "/slave/pose": {"visible": False}, "/master/pose": {"visible": False},
                   "/slave/pose_ref": {"visible": False}, "/master/stylus": {"visible": False}},
        "layers": {"grid": {"visible": True, "layerId": "foxglove.Grid", "frameId": "world",
                            "size": 2, "divisions": 20, "position": [0, 0, 0],
                            "rotation": [0, 0, 0], "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal",
                    "pointTopic": "/clicked_point", "poseEstimateTopic": "/initialpose"},
        "imageMode": {},
    }
    currents = {**_PLOT, "title": "master drive currents (A)",
                "paths": [_series(f"/master/motors.current[{i}]", f"{j} current")
                          for i, j in enumerate(MASTER_JOINTS)]}
    forces = {**_PLOT, "title": "forces (N): F/T reading (sensor frame), master rendered "
                                "(base frame)",
              "paths": [_series(f"/slave/wrench.force.{a}", f"F/T F{a}") for a in "xyz"]
              + [_series(f"/master/wrench_cmd.force.{a}", f"master F{a}") for a in "xyz"]}
    config = {"3D!robots": three_d, "Plot!pose_x": _pose_plot("x"),
              "Plot!pose_y": _pose_plot("y"), "Plot!pose_z": _pose_plot("z"),
              "Plot!currents": currents, "Plot!forces": forces,
              "RosOut!events": {"topicToRender": "/events", "searchTerms": [],
                                "minLogLevel": 1}}
    poses = {"first": "Plot!pose_x", "second": {"first": "Plot!pose_y", "second":
                                                "Plot!pose_z", "direction": "column"},
             "direction": "column", "splitPercentage": 33.3}
    right = {"first": poses, "second": {"first": "Plot!currents", "second": {
        "first": "Plot!forces", "second": "RosOut!events", "direction": "column",
        "splitPercentage": 70}, "direction": "column", "splitPercentage": 45},
        "direction": "column", "splitPercentage": 50}
    left = {"first": "3D!robots", "second": right, "direction": "row", "splitPercentage": 55}
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": left}


def topics(doc: dict | None = None) -> dict[str, set[str]]:
    """``{topic: {message paths}}`` the layout refers to (3D topics with an empty path)."""
    doc = layout() if doc is None else doc
    out: dict[str, set[str]] = {}
    for pid, cfg in doc["configById"].items():
        for p in cfg.get("paths", []):
            topic, _, path = p["value"].partition(".")
            out.setdefault(topic, set()).add(path)
        for t in cfg.get("topics", {}):
            out.setdefault(t, set())
        if "topicToRender" in cfg:
            out.setdefault(cfg["topicToRender"], set())
        if pid.startswith("3D!"):
            out.setdefault("/tf", set())  # the frames every entity is locked to
    return out


def main() -> None:
    LAYOUT_FILE.parent.mkdir(parents=True, exist_ok=True)
    LAYOUT_FILE.write_text(json.dumps(layout(), indent=2) + "\n")
    print(LAYOUT_FILE)


if __name__ == "__main__":
    main()
