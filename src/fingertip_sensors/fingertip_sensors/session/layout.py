"""The Foxglove layout shipped for the suite's topics (``layouts/fingertip.json``).

Built with ``foxglove.layouts`` so that the file is what the Foxglove app imports
(Layouts > Import). Regenerate the shipped file with
``python -m fingertip_sensors.session.layout > src/fingertip_sensors/layouts/fingertip.json``.
Plots use the header stamps, the time of the samples, so the model's predictions and the
measured forces line up on one axis as they do in the report.
"""

from __future__ import annotations

import json

import foxglove.layouts as fl

from fingertip_model import topics

__all__ = ["suite_layout"]


def _series(
    topic: str, path: str, label: str, color: str, *, dashed: bool = False, line: bool = True
) -> fl.PlotSeries:
    return fl.PlotSeries(
        value=f"{topics.absolute(topic)}{path}",
        label=label,
        color=color,
        timestamp_method="headerStamp",
        line_style="dashed" if dashed else None,
        show_line=line,
    )


def suite_layout() -> str:
    forces = fl.PlotPanel(
        title="Friction on the fingertip: sensors and model [N]",
        config=fl.PlotConfig(
            paths=[
                _series(topics.LOAD_CELL, ".wrench.force.x", "load cell force.x", "#1f77b4"),
                _series(
                    topics.MODEL_LOAD_CELL,
                    ".wrench.force.x",
                    "model load cell force.x",
                    "#1f77b4",
                    dashed=True,
                ),
                _series(topics.MICRO_SENSOR, ".wrench.force.x", "micro sensor force.x", "#ff7f0e"),
                _series(
                    topics.MODEL_MICRO_SENSOR,
                    ".wrench.force.x",
                    "model micro sensor force.x",
                    "#ff7f0e",
                    dashed=True,
                ),
            ]
        ),
    )
    normal = fl.PlotPanel(
        title="Normal forces [N]",
        config=fl.PlotConfig(
            paths=[
                _series(topics.LOAD_CELL, ".wrench.force.z", "load cell force.z", "#1f77b4"),
                _series(topics.MICRO_SENSOR, ".wrench.force.z", "micro sensor force.z", "#ff7f0e"),
            ]
        ),
    )
    model = fl.PlotPanel(
        title="Model: time to gross slip [s], stick ratio [-]",
        config=fl.PlotConfig(
            paths=[
                _series(topics.CONTACT, ".time_to_gross_slip", "time to gross slip", "#2ca02c"),
                _series(topics.CONTACT, ".stick_ratio", "stick ratio", "#9467bd"),
            ]
        ),
    )
    warnings = fl.PlotPanel(
        title="Slip warnings (kind: 0 incipient, 1 centre zone, 2 gross)",
        config=fl.PlotConfig(
            paths=[
                _series(topics.SLIP_WARNING, ".kind", "warning kind", "#d62728", line=False),
                _series(topics.GROUND_TRUTH, ".kind", "true event kind (bags)", "#7f7f7f", line=False),
            ]
        ),
    )
    raw = fl.RawMessagesPanel(
        title="Last warning", config=fl.RawMessagesConfig(topic_path=topics.absolute(topics.SLIP_WARNING))
    )
    state = fl.RawMessagesPanel(
        title="Detector state", config=fl.RawMessagesConfig(topic_path=topics.absolute(topics.SLIP_STATE))
    )
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=3,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=2, content=forces),
                            fl.SplitItem(content=normal),
                            fl.SplitItem(content=model),
                            fl.SplitItem(content=warnings),
                        ],
                    ),
                ),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column", items=[fl.SplitItem(content=raw), fl.SplitItem(content=state)]
                    ),
                ),
            ],
        )
    )
    return json.dumps(json.loads(layout.to_json()), indent=1) + "\n"


if __name__ == "__main__":
    print(suite_layout(), end="")
