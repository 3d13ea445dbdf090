"""The Foxglove layout shipped as docs/foxglove/wpt.json, built with the SDK's own layout
types (foxglove.layouts) from the channels in topics.py, so the two cannot drift
(tests/test_foxglove.py compares the file with `layout_json()`).

`python -m wpt_service.view.layout > docs/foxglove/wpt.json` writes it again."""

from __future__ import annotations

import json

import foxglove.layouts as fl

from wpt_service.view import topics
from wpt_service.view.geometry import BODY_FRAME, MAP_FRAME

_AXES = ("x (surge)", "y (sway)", "z (heave)", "K (roll)", "M (pitch)", "N (yaw)")


def _plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label) for path, label in series],
            show_legend=True,
            legend_display="top",
        ),
    )


def _adaptation(first: int, last: int, title: str) -> fl.PlotPanel:
    series = []
    for k in range(first, last):
        series.append((f"{topics.CONTROLLER}.w_hat[{k}]", f"ŵ {_AXES[k]}"))
        series.append((f"{topics.CONTROLLER}.w[{k}]", f"w {_AXES[k]}"))
    return _plot(title, series)


def layout() -> fl.Layout:
    """3-D scene and map on the left; on the right, in tabs: the adaptation (ŵ against w),
    the errors, the surge speed, the actuators; the flight's log below."""
    scene = fl.ThreeDeePanel(
        title="vehicle and mission (map frame, z up)",
        config=fl.ThreeDeeConfig(
            follow_tf=BODY_FRAME,
            fixed_frame=MAP_FRAME,
            topics={
                topics.TRACK: fl.BaseRendererPosesTopicSettings(visible=True, type="line"),
                topics.POSE: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow"),
                topics.MISSION: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            },
        ),
    )
    where = fl.MapPanel(title="on the map", config=fl.MapConfig(follow_topic=topics.FIX))
    c, a = topics.CONTROLLER, topics.ACTUATORS
    tabs = fl.TabContainer(
        tabs=[
            fl.TabItem(
                title="adaptation",
                content=fl.SplitContainer(
                    direction="column",
                    items=[
                        fl.SplitItem(content=_adaptation(0, 3, "ŵ against w: forces, N")),
                        fl.SplitItem(content=_adaptation(3, 6, "ŵ against w: moments, N m")),
                    ],
                ),
            ),
            fl.TabItem(
                title="errors",
                content=_plot(
                    "errors: e (11), z1 (31)",
                    [
                        (f"{c}.e", "e, distance to the way-point (m)"),
                        (f"{c}.z1[0]", "z1: ∫ũ dt (m)"),
                        (f"{c}.z1[1]", "z1: θ̃ (rad)"),
                        (f"{c}.z1[2]", "z1: ψ̃ (rad)"),
                        (f"{c}.V2", "V2 (35)"),
                    ],
                ),
            ),
            fl.TabItem(
                title="speed",
                content=_plot("surge: u against u_d (m/s)", [(f"{c}.u", "u"), (f"{c}.u_d", "u_d")]),
            ),
            fl.TabItem(
                title="actuators",
                content=fl.SplitContainer(
                    direction="column",
                    items=[
                        fl.SplitItem(
                            content=_plot(
                                "propeller (rpm)",
                                [(f"{a}.rpm", "rpm"), (f"{a}.rpm_max", "limit")],
                            )
                        ),
                        fl.SplitItem(
                            content=_plot(
                                "fins (rad)",
                                [
                                    (f"{a}.rudder_rad", "rudder"),
                                    (f"{a}.dive_rad", "dive planes"),
                                    (f"{a}.rudder_max_rad", "rudder limit"),
                                    (f"{a}.dive_max_rad", "dive-plane limit"),
                                ],
                            )
                        ),
                    ],
                ),
            ),
        ]
    )
    log = fl.LogPanel(title="flight log", config=fl.LogConfig(topic_to_render=topics.LOG))
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=3,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=2, content=scene),
                            fl.SplitItem(proportion=1, content=where),
                        ],
                    ),
                ),
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=2, content=tabs),
                            fl.SplitItem(proportion=1, content=log),
                        ],
                    ),
                ),
            ],
        )
    )


def layout_json() -> str:
    """The layout as docs/foxglove/wpt.json holds it (indented, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
