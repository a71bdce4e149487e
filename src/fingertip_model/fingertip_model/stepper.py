"""The online stepper's public import path (the code is in ``fingertip_model.stepping``).

``from fingertip_model.stepper import OnlineStepper, Record, SteppingError, numba_available``
is what the solvers, the benchmark and the model node import; the scheme and its reasons are
described in ``fingertip_model.stepping``.
"""

from fingertip_model.stepping import (
    Backend,
    ChainLike,
    OnlineStepper,
    Record,
    SteppingError,
    numba_available,
)

__all__ = ["Backend", "ChainLike", "OnlineStepper", "Record", "SteppingError", "numba_available"]
