"""Calibration maths and calibration-file validation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fingertip_sensors.device.calibration import CalibrationError, calibration_from_dict, load_calibration
from hypothesis import given, settings
from hypothesis import strategies as st

CONFIG = Path(__file__).resolve().parents[1] / "config"


def _doc(**changes: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "sensor": "test",
        "channels": 2,
        "outputs": ["force.x", "force.z"],
        "scale": [0.5, 2.0],
        "offset": [10, -4],
        "rated": [100.0, 100.0],
        "adc_range": [-1000, 1000],
    }
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


def test_scale_and_offset() -> None:
    cal = calibration_from_dict(_doc())
    assert cal.to_si([10, -4]) == (0.0, 0.0)
    assert cal.to_si([12, 0]) == (1.0, 8.0)


def test_full_matrix_with_cross_talk() -> None:
    cal = calibration_from_dict(_doc(scale=None, matrix=[[1.0, 0.5], [0.0, 2.0]], offset=[0, 0]))
    assert cal.to_si([2, 4]) == (4.0, 8.0)
    counts, _ = cal.to_counts([4.0, 8.0])
    assert counts == (2, 4)


def test_temperature_compensation_inverts() -> None:
    temperature = {
        "scale": 0.01,
        "offset": 0.0,
        "reference": 25.0,
        "zero_drift": [0.1, 0.0],
        "span_drift": [0.002, 0.0],
    }
    cal = calibration_from_dict(_doc(offset=[0, 0], scale=[0.001, 0.001], temperature=temperature))
    counts, t_counts = cal.to_counts([0.2, 0.3], celsius=35.0)
    assert t_counts == 3500
    assert cal.celsius(t_counts) == pytest.approx(35.0)
    # At 35 degC the raw reading is (0.2 * 1.02 + 0.1 * 10) = 1.204 N: clipped by the A/D at 1000 counts.
    assert counts == (1000, 300)
    counts, t_counts = cal.to_counts([0.1, 0.3], celsius=30.0)
    assert counts == (601, 300)  # 0.1 * 1.01 + 0.1 * 5 = 0.601 N
    si = cal.to_si(counts, t_counts)
    assert si == pytest.approx((0.1, 0.3), abs=1e-3)
    # Without the temperature reading the same counts would read uncompensated.
    assert cal.to_si(counts)[0] == pytest.approx(0.601)


@settings(max_examples=100, deadline=None)
@given(
    values=st.lists(st.floats(-9.0, 9.0), min_size=3, max_size=3),
    celsius=st.floats(-10.0, 60.0),
)
def test_shipped_calibrations_round_trip_within_quantisation(values: list[float], celsius: float) -> None:
    for name in ("pd3", "micro_sensor"):
        cal = load_calibration(CONFIG / f"{name}.yaml")
        scaled = [v * r / 10.0 for v, r in zip(values, cal.rated, strict=True)]
        counts, t_counts = cal.to_counts(scaled, celsius)
        back = cal.to_si(counts, t_counts)
        # Temperature quantisation (1/256 degC) adds a small drift error to the count quantisation.
        tolerance = [2 * q + 1e-4 * abs(v) + 1e-6 for q, v in zip(cal.quantum(), scaled, strict=True)]
        for want, got, tol in zip(scaled, back, tolerance, strict=True):
            assert abs(want - got) <= tol


def test_saturation_by_rated_range_and_by_adc_clipping() -> None:
    cal = calibration_from_dict(_doc(rated=[1.0, 100.0]))
    assert not cal.saturated([11, 0], cal.to_si([11, 0]))
    assert cal.saturated([20, 0], cal.to_si([20, 0]))  # 5 N > 1 N rated
    # Clipping alone: rated far above what the A/D range can read.
    wide = calibration_from_dict(_doc(rated=[1e6, 1e6]))
    assert not wide.saturated([999, -999], wide.to_si([999, -999]))
    assert wide.saturated([10, 1000], wide.to_si([10, 1000]))  # the top code
    assert wide.saturated([-1000, 0], wide.to_si([-1000, 0]))  # the bottom code


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"outputs": ["force.q", "force.z"]}, "outputs"),
        ({"scale": [1.0]}, "scale"),
        ({"scale": None}, "exactly one of 'matrix' or 'scale'"),
        ({"matrix": [[1.0, 0.0], [0.0, 1.0]]}, "exactly one of"),
        ({"scale": None, "matrix": [[1.0, 0.0]]}, "matrix: must be 2 rows"),
        ({"rated": [1.0, -1.0]}, "rated"),
        ({"adc_range": [5, 5]}, "adc_range"),
        ({"channels": 3}, "channels"),
        ({"offset": "zero"}, "offset"),
        ({"temperature": {"scale": 0.0, "zero_drift": [0, 0], "span_drift": [0, 0]}}, "temperature.scale"),
        ({"temperature": {"scale": 1.0, "zero_drift": [0], "span_drift": [0, 0]}}, "temperature.zero_drift"),
        # 16-bit readings at 0.01 degC span [-327.68, 327.67] degC: 1 + 0.01 (T - 25) reaches 0.
        ({"temperature": {"scale": 0.01, "zero_drift": [0, 0], "span_drift": [0.0, 0.01]}},
         r"temperature\.span_drift\[1\]: 0\.01 1/K .* = -2\.53 at T = -327\.7 degC"),
    ],
)
def test_bad_calibration_names_key(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(CalibrationError, match=message):
        calibration_from_dict(_doc(**changes), "bad.yaml")


def test_unreadable_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match=r"missing\.yaml"):
        load_calibration(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(CalibrationError, match="must be a mapping"):
        load_calibration(tmp_path / "list.yaml")


def test_a_yaml_syntax_error_is_one_line_naming_file_line_and_column(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("sensor: x\nchannels: 3\noutputs: [force.x, force.z\nmatrix: [[1, 0, 0]]\n")
    with pytest.raises(CalibrationError) as caught:
        load_calibration(path)
    assert str(caught.value) == (
        f"calibration {path}: not valid YAML at line 4, column 7: expected ',' or ']', but got ':' "
        "(while parsing a flow sequence begun at line 3, column 10)")
    path.write_text("sensor: x\n  channels: 3\n")
    one_line = r"^[^\n]*at line 2, column 11: mapping values are not allowed here$"
    with pytest.raises(CalibrationError, match=one_line):
        load_calibration(path)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(CalibrationError, match=r"^[^\n]*cannot be read: not UTF-8 text"):
        load_calibration(path)
    with pytest.raises(CalibrationError, match=r"cannot be read: Is a directory$"):
        load_calibration(tmp_path)


def test_shipped_files_describe_their_sensors() -> None:
    pd3 = load_calibration(CONFIG / "pd3.yaml")
    micro = load_calibration(CONFIG / "micro_sensor.yaml")
    assert pd3.outputs == micro.outputs == ("force.x", "force.z", "torque.y")
    assert not pd3.layout.with_temperature
    assert micro.layout.with_temperature


def test_a_diagonal_matrix_gives_what_the_same_scale_gives() -> None:
    """A diagonal matrix takes the per-channel path of ``to_si``; it must agree with the general one."""
    as_scale = calibration_from_dict(_doc())
    as_matrix = calibration_from_dict(_doc(scale=None, matrix=[[0.5, 0.0], [0.0, 2.0]]))
    crossed = calibration_from_dict(_doc(scale=None, matrix=[[0.5, 0.25], [0.0, 2.0]]))
    for counts in ([10, -4], [12, 0], [-1000, 1000], [3, 7]):
        assert as_scale.to_si(counts) == as_matrix.to_si(counts)
    assert crossed.to_si([12, 0]) == (0.5 * 2 + 0.25 * 4, 8.0)


_MATRICES = st.lists(
    st.lists(
        st.floats(-1e3, 1e3, allow_nan=False).map(lambda v: 0.0 if abs(v) < 1.0 else v),
        min_size=3,
        max_size=3,
    ),
    min_size=1,
    max_size=3,
)


@settings(max_examples=200, deadline=None)
@given(
    matrix=_MATRICES,
    offset=st.lists(st.sampled_from([0.0, 3.0, -2.5]), min_size=3, max_size=3),
    counts=st.lists(st.integers(-1100, 1100), min_size=3, max_size=3),
    temperature=st.one_of(st.none(), st.integers(-3000, 3000)),
    rated=st.floats(1.0, 1e6),
)
def test_the_fused_converter_gives_what_to_si_and_saturated_give(
    matrix: list[list[float]], offset: list[float], counts: list[int], temperature: int | None, rated: float
) -> None:
    """The driver's generated converter must be the same arithmetic as ``to_si`` + ``saturated``."""
    doc = _doc(scale=None, matrix=matrix, offset=offset, channels=3, rated=[rated] * len(matrix))
    doc["outputs"] = ["force.x", "force.z", "torque.y"][: len(matrix)]
    if temperature is not None:
        doc["temperature"] = {
            "scale": 0.01,
            "offset": 1.5,
            "reference": 25.0,
            "zero_drift": [1e-3, -2e-3, 0.0][: len(matrix)],
            "span_drift": [-2e-4, 1e-4, 0.0][: len(matrix)],
        }
    cal = calibration_from_dict(doc)
    values, saturated = cal.converter()(counts, temperature)
    expected = cal.to_si(counts, temperature)
    assert values == expected
    assert saturated == cal.saturated(counts, expected)


@pytest.mark.parametrize("name", ["pd3.yaml", "micro_sensor.yaml"])
def test_the_fused_converter_of_the_shipped_files(name: str) -> None:
    cal = load_calibration(CONFIG / name)
    convert = cal.converter()
    t = 1234 if cal.temperature is not None else None
    low, high = cal.adc_range
    for counts in ([0, 0, 0], [1, -7, 300], [low, 0, 0], [0, high, 0], [high // 2, low // 3, 12345 % high]):
        values, saturated = convert(counts, t)
        assert values == cal.to_si(counts, t)
        assert saturated == cal.saturated(counts, values)
    diagonal = calibration_from_dict(_doc())  # the `scale` path, with offsets
    for counts in ([10, -4], [12, 0], [-1000, 1000], [3, 7]):
        assert diagonal.converter()(counts, None) == (
            diagonal.to_si(counts),
            diagonal.saturated(counts, diagonal.to_si(counts)),
        )


def test_the_fused_converter_judges_clipping_on_the_raw_counts() -> None:
    doc = _doc(scale=None, matrix=[[0.0, 0.0, 0.0]], offset=[0.0, 0.0, 3.0], channels=3, rated=[1.0])
    doc["outputs"] = ["force.x"]
    cal = calibration_from_dict(doc)
    counts = [0, 0, cal.adc_range[0] + 3]  # inside the A/D range, at its edge once the offset is off
    values, saturated = cal.converter()(counts, None)
    assert saturated == cal.saturated(counts, values) is False
