"""Tare maths: averaging, NaN axes, reset and cancel."""

from __future__ import annotations

import math

import pytest
from fingertip_sensors.device.tare import Tare


def test_tare_averages_and_resets() -> None:
    tare = Tare(2)
    assert tare.apply([1.0, 2.0]) == (1.0, 2.0)
    assert not tare.collecting and tare.subtract is None
    tare.start(4)
    assert tare.collecting
    done = [tare.add([float(i), math.nan if i == 0 else 10.0]) for i in range(4)]
    assert done == [False, False, False, True]
    assert tare.bias == (1.5, 10.0)  # NaN samples do not count towards that axis' mean
    assert tare.wait(0.0)
    assert not tare.collecting and tare.subtract == (1.5, 10.0)  # what the reader thread reads
    assert tare.apply([1.5, 11.0]) == (0.0, 1.0)
    assert not tare.add([100.0, 100.0])  # no tare running: the bias stays
    tare.reset()
    assert tare.bias == (0.0, 0.0)
    assert tare.subtract is None
    with pytest.raises(ValueError, match="samples=0"):
        tare.start(0)


def test_tare_cancel_keeps_old_bias() -> None:
    tare = Tare(1)
    tare.start(1)
    tare.add([2.0])
    tare.start(10)
    tare.add([50.0])
    tare.cancel()
    assert tare.bias == (2.0,)
