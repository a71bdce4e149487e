"""Solver 1, the reference: event-driven, exact between stick/slip events.

Between events the set of slipping ("free") ends and their slip directions are fixed, the stuck
ends do not move, and the base moves on one affine piece: the free ends obey a linear ODE with
affine forcing, solved in closed form from the free set's modes. Everything an event depends on
is then a sum of exponentials plus an affine term, swept by a compiled loop and polished to
~1e-13 s; at each event a small complementarity problem decides which ends stick and slip.

* ``system``: the chain's matrices and per-end constants as the solver reads them;
* ``modes``: modal analysis of each free set (built once, on first use);
* ``closed_form``: one segment in closed form, its stuck ends' forces, its energy integrals;
* ``locate``: the segment's constraints and the first time one reaches zero;
* ``sweep``: the compiled sweep that finds it;
* ``decide``: the stick/slip decision at an event, ties included;
* ``solver``: :class:`EventSolver`, the time loop and its bookkeeping, sampling, and
  ``solve_event``, registered as ``"event"``.
"""

from fingertip_model.solvers.event.solver import EventSolver, solve_event

__all__ = ["EventSolver", "solve_event"]
