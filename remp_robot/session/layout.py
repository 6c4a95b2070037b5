"""The Foxglove layout for a session or a live run, built with ``foxglove.layouts``.

``remp_robot/data/foxglove-layout.json`` is this layout written out (``python -m
remp_robot.session.layout`` rewrites it; a test checks that it is current and that
every topic it names is in a recorded session).  Panels: the 3-D view (the table, fence,
objects, goals and plan from ``/scene``, the arm drawn from ``/robot_description`` by the
transforms on ``/tf``), the camera, the perception's top view with the perceived outlines,
the log, and a plot of the vacuum.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from foxglove import layouts as L

LAYOUT_PATH = Path(__file__).resolve().parents[1] / "data" / "foxglove-layout.json"


def build_layout() -> L.Layout:
    three_d = L.ThreeDeePanel(title="cell (3-D): objects as seen, goals as ghosts, the plan", config=L.ThreeDeeConfig(
        follow_tf="workspace",
        topics={"/scene": L.BaseRendererSceneUpdateTopicSettings(visible=True, show_outlines=True),
                "/camera/color": L.BaseRendererCameraTopicSettings(visible=False)},
        layers={"grid": L.BaseRendererGridLayerSettings(layer_id="foxglove.Grid", frame_id="workspace",
                                                        visible=True, size=2.0, divisions=20),
                "arm": L.BaseRendererUrdfLayerSettings(layer_id="foxglove.Urdf", label="UR5e + VGC-10 + camera",
                                                       source_type="topic", topic="/robot_description",
                                                       control_mode="transforms", visible=True)}))
    camera = L.ImagePanel(title="camera", config=L.ImageConfig(image_mode=L.ImageModeConfig(
        image_topic="/camera/color", calibration_topic="/camera/calibration")))
    top = L.ImagePanel(title="perceived outlines (top view)", config=L.ImageConfig(image_mode=L.ImageModeConfig(
        image_topic="/perception/ortho", annotations={"/perception/annotations": L.ImageAnnotationSettings(
            visible=True)})))
    logs = L.LogPanel(title="log", config=L.LogConfig(topic_to_render="/log", min_log_level=2))
    vacuum = L.PlotPanel(title="vacuum", config=L.PlotConfig(paths=[
        L.PlotSeries(value="/remp/vacuum.holding", label="holding", enabled=True, line_interpolation="step"),
        L.PlotSeries(value="/remp/vacuum.on", label="asked on", enabled=True, line_interpolation="step"),
        L.PlotSeries(value="/remp/vacuum.pct", label="vacuum %", enabled=True, use_right_y_axis=True)],
        show_legend=True))
    right = L.SplitContainer(direction="column", items=[
        L.SplitItem(content=camera), L.SplitItem(content=top), L.SplitItem(content=vacuum, proportion=0.6)])
    left = L.SplitContainer(direction="column", items=[L.SplitItem(content=three_d, proportion=3),
                                                       L.SplitItem(content=logs)])
    return L.Layout(content=L.SplitContainer(direction="row", items=[L.SplitItem(content=left, proportion=2),
                                                                     L.SplitItem(content=right)]))


def layout_json() -> str:
    return json.dumps(json.loads(build_layout().to_json()), indent=1, sort_keys=True) + "\n"


def layout_topics(doc) -> set[str]:
    """Every topic a layout document names (image, calibration, annotation, 3-D, URDF, log, plot paths)."""
    found: set[str] = set()

    def walk(v, key=""):
        if isinstance(v, dict):
            for k, x in v.items():
                if k in ("topics", "annotations") and isinstance(x, dict):
                    found.update(t for t in x if t.startswith("/"))
                walk(x, k)
        elif isinstance(v, list):
            for x in v:
                walk(x, key)
        elif isinstance(v, str) and v.startswith("/"):
            if key in ("imageTopic", "calibrationTopic", "topic", "topicToRender"):
                found.add(v)
            elif key == "value":
                found.add(v.split(".", 1)[0])
    walk(doc)
    return found


def main() -> int:
    LAYOUT_PATH.write_text(layout_json(), encoding="utf-8")
    print(LAYOUT_PATH)
    return 0


if __name__ == "__main__":
    sys.exit(main())
