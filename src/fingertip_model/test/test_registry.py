"""The solver registry: one check of every solver's options, with one message."""

import re

import pytest
from fingertip_model.scene import Scene
from fingertip_model.solvers import available, get_solver, solver_options

from fingertip_model import simulate

# Each solver's options as its signature declares them, in that order: the registry derives
# them, and this pins them.
_ACCEPTED = {
    "event": "output_step, progress",
    "quasistatic": "output_step",
    "stepper": "dt, theta, duration, record_every, backend",
    "naive": "dt, duration, restick, record_every, backend",
    "radau": "rtol, atol, record_dt, duration, max_events, max_step",
    "bdf": "rtol, atol, record_dt, duration, max_events, max_step",
    "lsoda": "rtol, atol, record_dt, duration, max_events, max_step",
}


def _single() -> Scene:
    return Scene(radius=0.010, depth=4e-5, mu_s=0.5, mu_k=0.5, duration=0.1)


def test_every_solver_declares_its_options() -> None:
    assert set(available()) == set(_ACCEPTED)
    for name, accepted in _ACCEPTED.items():
        assert ", ".join(solver_options(name)) == accepted


@pytest.mark.parametrize("name", sorted(_ACCEPTED))
def test_an_unknown_option_is_refused_by_name_value_and_the_accepted_ones(name: str) -> None:
    want = f"{name} solver: unknown option 'bogus' = 1.5; allowed: {_ACCEPTED[name]}"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        simulate(_single(), solver=name, bogus=1.5)
    # The callable the registry hands out checks the same way, before the solver runs.
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        get_solver(name)(_single(), bogus=1.5)


def test_several_unknown_options_are_all_named() -> None:
    want = ("stepper solver: unknown options 'dtt' = 0.001, 'steps' = 10; "
            f"allowed: {_ACCEPTED['stepper']}")
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        simulate(_single(), solver="stepper", steps=10, dtt=1e-3)


def test_the_ivp_methods_refuse_a_method_of_their_own() -> None:
    want = f"radau solver: unknown option 'method' = 'bdf'; allowed: {_ACCEPTED['radau']}"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        simulate(_single(), solver="radau", method="bdf")


def test_an_unknown_solver_is_refused_with_the_available_ones() -> None:
    want = f"solver: got 'no_such_solver'; allowed: {sorted(_ACCEPTED)}"
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        simulate(_single(), solver="no_such_solver")
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        solver_options("no_such_solver")
