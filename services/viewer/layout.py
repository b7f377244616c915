"""The Foxglove layout of the viewer's channels: one 3-D scene and the time series.

Two files, the same panels:

* ``docs/foxglove_layout.json``: the classic layout format (``configById`` + ``layout``), what
  Foxglove's "Import layout" reads, and Lichtblick and Foxglove Studio 1.x too (the screenshot
  in docs/foxglove.md was taken with it);
* ``docs/foxglove_layout.sdk.json``: the same in the format of foxglove-sdk's
  ``foxglove.layouts`` (Foxglove's newer layout files).

``python -m services.viewer.layout DIR`` writes both (tests/viewer checks the committed files
are what this module writes).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["PLOTS", "SCENE_TOPICS", "classic_layout", "sdk_layout", "write_layouts"]

# the 3-D panel's topics and how each is drawn
SCENE_TOPICS: dict[str, dict[str, Any]] = {
    "/scene/room": {"visible": True},
    "/scene/robot": {"visible": True},
    "/scene/obstacles": {"visible": True},
    "/scene/plan": {"visible": True},
    "/scene/commands": {"visible": True},
    "/lidar": {
        "visible": True,
        "pointSize": 3,
        "colorMode": "colormap",
        "colorMap": "turbo",
        "colorField": "z",
        "decayTime": 0,
    },
    "/planner/path": {"visible": False},  # the same as /scene/plan's green line; for panels that want poses
    "/planner/human_path": {"visible": False},
}

# (title, [(message path, label), ...])
PLOTS: list[tuple[str, list[tuple[str, str]]]] = [
    (
        "theta-hat (the operator model's estimate)",
        [
            ("/plot/planner.theta_hat[0]", "theta1_xy"),
            ("/plot/planner.theta_hat[1]", "theta1_yaw"),
            ("/plot/planner.theta_hat[2]", "theta2"),
            ("/plot/planner.theta_hat[3]", "theta3"),
        ],
    ),
    (
        "lambda and the commands [m/s]",
        [
            ("/plot/planner.lambda", "lambda"),
            ("/plot/commands.operator_v", "operator v"),
            ("/plot/commands.blended_v", "blended v"),
            ("/plot/commands.safe_v", "after safety v"),
        ],
    ),
    (
        "clearance [m]",
        [
            ("/plot/clearance.footprint_obstacle_m", "footprint to cylinder (truth)"),
            ("/plot/clearance.footprint_wall_m", "footprint to wall (truth)"),
            ("/plot/planner.min_barrier_m", "min barrier h (planner)"),
        ],
    ),
    (
        "solve time [ms], failed solves, deadline misses",
        [
            ("/plot/planner.solve_ms", "planner solve [ms]"),
            ("/plot/planner.failed_solves", "failed solves"),
            ("/plot/misses.total", "deadline misses (all services)"),
        ],
    ),
]

_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"]
_CAMERA = {
    "distance": 7.0,
    "perspective": True,
    "phi": 50.0,
    "thetaOffset": 0.0,
    "targetOffset": [0.0, 0.0, 0.0],
    "target": [0.0, 0.0, 0.0],
    "targetOrientation": [0.0, 0.0, 0.0, 1.0],
    "fovy": 45.0,
    "near": 0.01,
    "far": 5000.0,
}


def classic_layout() -> dict[str, Any]:
    """The classic layout JSON (configById, layout): Foxglove's import, Lichtblick, Studio 1.x."""
    config: dict[str, Any] = {
        "3D!tandem": {
            "cameraState": _CAMERA,
            "followMode": "follow-position",
            "followTf": "base",
            "scene": {"enableStats": False, "backgroundColor": "#15171c"},
            "transforms": {"frame:truth": {"visible": True}, "frame:base": {"visible": True}},
            "topics": SCENE_TOPICS,
            "layers": {
                "grid": {
                    "visible": True,
                    "frameId": "world",
                    "size": 20,
                    "divisions": 20,
                    "lineWidth": 1,
                    "color": "#248eff55",
                    "position": [0, 0, 0],
                    "rotation": [0, 0, 0],
                    "layerId": "foxglove.Grid",
                }
            },
            "publish": {"type": "point"},
            "imageMode": {},
        }
    }
    plot_ids = []
    for i, (title, series) in enumerate(PLOTS):
        pid = f"Plot!tandem{i}"
        plot_ids.append(pid)
        config[pid] = {
            "title": title,
            "paths": [
                {"value": v, "label": lab, "enabled": True, "timestampMethod": "receiveTime", "color": _COLORS[j]}
                for j, (v, lab) in enumerate(series)
            ],
            "showXAxisLabels": True,
            "showYAxisLabels": True,
            "showLegend": True,
            "legendDisplay": "floating",
            "isSynced": True,
            "xAxisVal": "timestamp",
            "sidebarDimension": 240,
        }
    right: Any = plot_ids[-1]
    for pid in reversed(plot_ids[:-1]):
        right = {"direction": "column", "first": pid, "second": right, "splitPercentage": 100 / (1 + _depth(right))}
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"direction": "row", "first": "3D!tandem", "second": right, "splitPercentage": 60},
    }


def _depth(node: Any) -> int:
    return 1 if isinstance(node, str) else _depth(node["first"]) + _depth(node["second"])


def sdk_layout() -> str:
    """The same panels in foxglove-sdk's layout format (``foxglove.layouts``)."""
    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(
        title="scene",
        config=fl.ThreeDeeConfig(
            follow_tf="base",
            follow_mode="follow-position",
            topics={
                name: (
                    fl.BaseRendererPointCloudTopicSettings(
                        visible=s["visible"], point_size=s["pointSize"], color_mode="colormap", color_map="turbo",
                        color_field="z",
                    )
                    if name == "/lidar"
                    else fl.BaseRendererSceneUpdateTopicSettings(visible=s["visible"])
                )
                for name, s in SCENE_TOPICS.items()
                if not name.startswith("/planner/")
            },
        ),
    )  # fmt: skip
    plots = [
        fl.SplitItem(
            content=fl.PlotPanel(
                title=title,
                config=fl.PlotConfig(
                    paths=[fl.PlotSeries(value=v, label=lab, color=_COLORS[j]) for j, (v, lab) in enumerate(series)],
                    show_legend=True,
                ),
            )
        )
        for title, series in PLOTS
    ]
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=scene),
                fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=plots)),
            ],
        )
    )
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def write_layouts(out_dir: str | Path) -> list[Path]:
    d = Path(out_dir)
    a, b = d / "foxglove_layout.json", d / "foxglove_layout.sdk.json"
    a.write_text(json.dumps(classic_layout(), indent=2) + "\n")
    b.write_text(sdk_layout())
    return [a, b]


if __name__ == "__main__":
    for p in write_layouts(sys.argv[1] if len(sys.argv) > 1 else "docs"):
        print(p)
