"""The one parameter convention (``fingertip_model.ros.parameters``) on an in-process rclpy node.

Start-up overrides go in as a node's ``parameter_overrides`` (where rclpy also puts those of
``--ros-args -p``); run-time sets go through ``Node.set_parameters``, the call the SetParameters
service makes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from fingertip_model.ros.entry import StartupError  # noqa: E402
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

SPECS = [
    ParameterSpec("rate", 1.0, "Replay rate [1]", low=0.001, high=1000.0),
    ParameterSpec("gain", 2.0, "Gain [1]", read_only=False, low=0.0, high=10.0),
    ParameterSpec("count", 100, "Samples [1]", read_only=False, low=1, high=100_000),
    ParameterSpec("mode", "fast", "Mode", read_only=False, choices=("fast", "slow")),
    ParameterSpec("rate_hz", 1000.0, "Rate [Hz]", low=1.0, high=math.inf),
]


@pytest.fixture
def context() -> Iterator[Any]:
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def _node(context: Any, **overrides: Any) -> Any:
    return rclpy.create_node(
        "params_probe", context=context,
        parameter_overrides=[Parameter(name, value=value) for name, value in overrides.items()])


def test_an_integer_for_a_double_is_that_double_at_start_up(context: Any) -> None:
    node = _node(context, rate=2, gain=3)
    params = ParameterSet(node, SPECS)
    assert (params["rate"], params["gain"]) == (2.0, 3.0)
    assert isinstance(params["rate"], float)
    assert node.get_parameter("rate").type_ == Parameter.Type.DOUBLE
    node.destroy_node()


def test_every_bad_start_override_is_one_sentence_naming_it(context: Any) -> None:
    node = _node(context, rate=-1, count="abc", mode="medium", rat=2.0, rate_hz=0.5)
    with pytest.raises(StartupError) as caught:
        ParameterSet(node, SPECS)
    assert caught.value.status == 2
    assert list(caught.value.reasons) == [
        "parameter rate=-1.0 refused: allowed is 0.001..1000",
        "parameter count='abc' refused: allowed is an integer",
        "parameter mode='medium' refused: allowed is one of fast, slow",
        "parameter rate_hz=0.5 refused: allowed is a finite number >= 1",
        "parameter rat=2.0 refused: params_probe has no parameter 'rat'; it accepts count, gain, mode, "
        "rate, rate_hz",
    ]
    node.destroy_node()


def test_collected_start_refusals_keep_the_defaults(context: Any) -> None:
    node = _node(context, gain=11.0)
    params = ParameterSet(node, SPECS, collect_errors=True)
    assert params.errors == ["parameter gain=11.0 refused: allowed is 0..10"]
    assert params["gain"] == 2.0
    node.destroy_node()


def test_run_time_sets_are_refused_in_the_same_words_and_the_last_good_value_stays(context: Any) -> None:
    node = _node(context)
    params = ParameterSet(node, SPECS)
    changes: list[tuple[str, Any]] = []
    params.on_change = lambda name, value: changes.append((name, value))

    def set_one(name: str, value: Any) -> Any:
        return node.set_parameters([Parameter(name, value=value)])[0]

    assert set_one("gain", 4).successful  # an integer for a double
    assert node.get_parameter("gain").value == 4.0 and changes == [("gain", 4.0)]
    cases = {
        ("gain", "high"): "parameter gain='high' refused: allowed is a number",
        ("count", 2.5): "parameter count=2.5 refused: allowed is an integer",
        ("count", 0): "parameter count=0 refused: allowed is 1..100000",
        ("mode", "medium"): "parameter mode='medium' refused: allowed is one of fast, slow",
        ("rate", 5.0): "parameter rate=5.0 refused: allowed only at start-up, it is read-only "
                       "(--ros-args -p rate:=...)",
        ("rat", 5.0): "parameter rat=5.0 refused: params_probe has no parameter 'rat'; it accepts count, "
                      "gain, mode, rate, rate_hz",
    }
    for (name, value), reason in cases.items():
        result = set_one(name, value)
        assert (result.successful, result.reason) == (False, reason)
    assert (params["gain"], params["count"], params["mode"], params["rate"]) == (4.0, 100, "fast", 1.0)
    assert node.get_parameter("count").value == 100 and not node.has_parameter("rat")
    assert changes == [("gain", 4.0)]
    # Two refusals in one atomic set: both reasons, nothing applied.
    result = node.set_parameters_atomically([Parameter("gain", value=-1.0), Parameter("count", value=7)])
    assert not result.successful and result.reason == "parameter gain=-1.0 refused: allowed is 0..10"
    result = node.set_parameters_atomically([Parameter("gain", value=-1.0), Parameter("rat", value=1)])
    assert result.reason.count("refused") == 2
    assert params["count"] == 100
    # Parameters rclpy declares itself keep its rules.
    assert set_one("use_sim_time", False).successful
    node.destroy_node()
