"""json_safe: strict JSON for every value the package writes."""

import json
import math

import numpy as np
from fingertip_model.jsonsafe import json_safe


def test_nan_is_null_and_infinities_are_strings_at_any_depth() -> None:
    value = {"a": math.nan, "b": [1.0, math.inf, (-math.inf, 2)], 3: {"c": np.float64("nan")},
             "d": np.array([0.5, np.inf]), "e": np.int64(7), "f": np.bool_(True), "g": "text", "h": None}
    safe = json_safe(value)
    assert safe == {"a": None, "b": [1.0, "inf", ["-inf", 2]], "3": {"c": None}, "d": [0.5, "inf"],
                    "e": 7, "f": True, "g": "text", "h": None}
    assert type(safe["e"]) is int and type(safe["f"]) is bool
    text = json.dumps(safe, allow_nan=False)
    back = json.loads(text)
    assert float(back["b"][1]) == math.inf and float(back["b"][2][0]) == -math.inf


def test_finite_values_pass_unchanged() -> None:
    value = {"x": 0.1 + 0.2, "y": [1, 2, 3], "z": -0.0}
    assert json_safe(value) == value
    assert math.copysign(1.0, json_safe(value)["z"]) == -1.0
