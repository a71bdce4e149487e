"""Values made writable as strict JSON (``json.dumps(..., allow_nan=False)``).

JSON has no NaN or infinity. The package writes NaN (an undefined value: no gross slip, a
figure not measured) as ``null`` and an infinity as the string ``"inf"`` or ``"-inf"``, so a
reader can tell the two apart (``float(x)`` turns the strings back). numpy scalars and arrays
become Python numbers and lists, tuples become lists, mapping keys become strings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_safe"]


def json_safe(obj: Any) -> Any:
    """``obj`` with every NaN as None and every infinity as "inf" / "-inf", recursively."""
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, float):
        if math.isnan(obj):
            return None
        if math.isinf(obj):
            return "inf" if obj > 0 else "-inf"
        return obj
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj
