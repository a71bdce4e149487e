"""Fixtures of the multi-host tests: a lab of network namespaces, removed after each test, and the
figures each test prints (and appends to ``$FINGERTIP_MULTIHOST_FIGURES`` as JSON lines when set)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from _netlab import Lab, unavailable

_WHY_NOT = unavailable()


@pytest.fixture
def make_lab(lab_namespaces: Any, tmp_path: Path) -> Iterator[Callable[..., Lab]]:
    """``make_lab(wire="bridge" | "emulated", profile=...)``: a started lab, closed after the test."""
    if _WHY_NOT is not None:
        pytest.skip(f"multi-host tests skipped: {_WHY_NOT}")
    labs: list[Lab] = []

    def make(**kwargs: Any) -> Lab:
        lab = Lab(lab_namespaces, tmp_path / f"lab{len(labs)}", **kwargs)
        labs.append(lab)
        return lab.start()

    try:
        yield make
    finally:
        for lab in labs:
            lab.close()
    for lab in labs:
        assert not lab.leftovers(), f"lab {lab.tag} left {lab.leftovers()}"


@pytest.fixture
def figures(request: pytest.FixtureRequest) -> Callable[..., None]:
    """``figures(**values)``: print the measured figures of this test and keep them for the README."""

    def record(**values: Any) -> None:
        # The machine's load goes with every figure: the timings here depend on it.
        load = [round(x, 1) for x in os.getloadavg()]
        line = json.dumps({"test": request.node.name, "load_average": load, **values}, sort_keys=True)
        print(f"FIGURES {line}")
        target = os.environ.get("FINGERTIP_MULTIHOST_FIGURES")
        if target:
            with open(target, "a") as handle:
                handle.write(line + "\n")

    return record
