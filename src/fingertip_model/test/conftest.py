"""The package's tests run from a source checkout as they are, without the colcon overlay.

With the overlay sourced (``. scripts/env.sh``) or the package installed, ``fingertip_model``
imports from there; otherwise its source root (the folder above this one) goes on the path.
"""

import importlib.util
import sys
from pathlib import Path

if importlib.util.find_spec("fingertip_model") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
