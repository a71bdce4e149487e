"""The online stepper: one chain stepped by the base state, one step or many per call.

:class:`OnlineStepper` owns the state between steps (the packed arrays of
``stepping.kernel``) and hands each call to the kernel: ``step`` for the online node, one tick
at a time, ``advance`` for a whole drive in one compiled call (what ``simulate`` runs).
"""

from __future__ import annotations

import copy
import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from fingertip_model._jit import NUMBA_AVAILABLE, Backend, kernel_for, resolve_backend
from fingertip_model.stepping.kernel import (
    I_ST,
    I_VIOL,
    K_DAMPED,
    K_UNSLIPPED,
    N_ISC,
    N_SCALARS,
    N_STATE,
    N_WORK,
    P_DIAG,
    P_OFF,
    P_RK,
    P_RS,
    S_DDAMP,
    S_DFRIC,
    S_DT,
    S_GROSS,
    S_KS,
    S_RMAX,
    S_S1,
    S_SD1,
    S_TH,
    S_WORK,
    W_CP,
    W_E,
    W_G,
    W_RHO,
    W_RSIG,
    X_F,
    X_FIRST,
    X_U,
    X_V,
    run_kernel,
)
from fingertip_model.stepping.matrices import ChainLike, pack

__all__ = ["OnlineStepper", "Record", "SteppingError", "numba_available"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def numba_available() -> bool:
    """Whether the compiled backend can be used."""
    return NUMBA_AVAILABLE


class Record(NamedTuple):
    """What ``OnlineStepper.advance`` recorded: row 0 the state on entry, then every sample."""

    position: FloatArray  # (samples + 1, n) displacement of each free end [m]
    velocity: FloatArray  # (samples + 1, n) [m/s]
    friction: FloatArray  # (samples + 1, n) mean friction over the step before the sample [N]
    stuck: BoolArray  # (samples + 1, n)
    energy: FloatArray  # (samples + 1, 3) accumulated work, friction and damping dissipation [J]


class SteppingError(RuntimeError):
    """The friction problem of one step could not be solved (should not happen: P-matrix)."""


class OnlineStepper:
    """Fixed-step Moreau-Jean stepper of one chain, driven by the base state one step at a time.

    ``step(base_position, base_velocity)`` advances ``dt`` to the given base state at the new
    time. Positions are displacements of the free ends from their rest positions, as in
    ``Result.position``; friction is the mean friction force on each end over the last step
    (sign of MODEL.md: ``m X'' = ... - f``).
    """

    def __init__(
        self,
        chain: ChainLike,
        dt: float = 1e-3,
        *,
        theta: float = 1.0,
        base_position: float = 0.0,
        base_velocity: float = 0.0,
        time: float = 0.0,
        backend: Backend | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt = {dt!r} s: must be a finite positive step")
        if not (0.5 <= theta <= 1.0):
            raise ValueError(f"theta = {theta!r}: must lie in [0.5, 1]")
        self.backend: Backend = resolve_backend(backend)
        self._run: Any = kernel_for(run_kernel, self.backend)
        self.dt = float(dt)
        self.theta = float(theta)
        packed = pack(chain, self.dt, self.theta)
        par = packed.par
        n = par.shape[0]
        self.rest_position = np.array(chain.rest_position, dtype=np.float64)
        self._x = np.zeros((n, 4))
        self._x[:, X_FIRST] = np.nan
        # The initial partition is all sticking, whose factors (work's g, e, cp) are zero.
        self._state = np.zeros((N_STATE, n), dtype=np.int64)
        self._isc = np.zeros(N_ISC, dtype=np.int64)
        self._isc[K_UNSLIPPED] = n
        self._isc[K_DAMPED] = int(packed.damped)
        ks = packed.link_stiffness
        self._par = par
        self._work = np.zeros((n, N_WORK))
        # The limits of the initial partition, all sticking (rho = dt mu_s F_n, rho s = 0).
        self._work[:, W_RHO] = par[:, P_RS]
        self._sc = np.zeros(N_SCALARS)
        self._sc[S_KS] = ks
        self._sc[S_DT] = self.dt
        self._sc[S_TH] = self.theta
        self._sc[S_S1] = float(base_position)
        self._sc[S_SD1] = float(base_velocity)
        self._sc[S_GROSS] = math.nan
        # As the kernel forms it, a max from 0 (the limits are finite and >= 0).
        self._sc[S_RMAX] = max(0.0, float(np.max(par[:, P_RS])))
        # step() runs the same kernel for one step, with a reused drive column and record
        # arrays of no rows.
        self._drive1 = np.zeros((2, 1))
        self._no_record = (np.empty((0, n)), np.empty((0, n)), np.empty((0, n)),
                           np.empty((0, n), dtype=np.bool_), np.empty((0, 3)))
        self._t0 = float(time)
        self._steps = 0
        self.solves = 0  # total linear solves, a measure of pivoting effort

    # -- state ----------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self._x.shape[0])

    @property
    def time(self) -> float:
        return self._t0 + self._steps * self.dt

    @property
    def position(self) -> FloatArray:
        """Displacement of each free end from its rest position [m] (a copy)."""
        return np.array(self._x[:, X_U], dtype=np.float64)

    @property
    def velocity(self) -> FloatArray:
        return np.array(self._x[:, X_V], dtype=np.float64)

    @property
    def friction(self) -> FloatArray:
        """Mean friction force on each end over the last step [N]."""
        return np.array(self._x[:, X_F], dtype=np.float64)

    @property
    def stuck(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self._state[I_ST] == 0)

    @property
    def slip_direction(self) -> IntArray:
        """-1/+1 for ends slipping towards -x/+x, 0 for sticking ends."""
        return np.array(self._state[I_ST], dtype=np.int64)

    @property
    def first_slip_time(self) -> FloatArray:
        """Time of the end of the step in which each end first slipped [s], NaN if never."""
        return np.array(self._x[:, X_FIRST], dtype=np.float64)

    @property
    def gross_slip_time(self) -> float:
        """t_A: the first-slip time of the last end to slip [s], NaN until every end has slipped."""
        return float(self._sc[S_GROSS])

    @property
    def base_position(self) -> float:
        return float(self._sc[S_S1])

    @property
    def base_velocity(self) -> float:
        return float(self._sc[S_SD1])

    def contact_values(self, end: int) -> tuple[float, float, float]:
        """(total friction [N], base position [m], displacement of ``end`` [m]), read in place: the
        online model's per-sample summary, which the copying properties made several times dearer.
        The sum is numpy's over the same values in the same order as ``friction.sum()``."""
        x = self._x
        return float(np.add.reduce(x[:, X_F])), float(self._sc[S_S1]), float(x[end, X_U])

    @property
    def energy_flows(self) -> tuple[float, float, float]:
        """Accumulated (work of the base, friction dissipation, damping dissipation) [J]."""
        sc = self._sc
        return float(sc[S_WORK]), float(sc[S_DFRIC]), float(sc[S_DDAMP])

    # -- stepping ---------------------------------------------------------------------------
    def step(self, base_position: float, base_velocity: float) -> None:
        """Advance one step ``dt`` to the base state (position [m], velocity [m/s]) at t + dt."""
        sc = self._sc
        drive = self._drive1
        drive[0, 0] = base_position
        drive[1, 0] = base_velocity
        solves: int = self._run(self._x, self._state, self._par, sc, self._work, self._isc, drive,
                                self._t0, self._steps, 1, *self._no_record)
        if solves < 0:
            raise SteppingError(
                f"friction pivoting did not converge at t = {self.time:.9g} s (dt = {self.dt:g} s)")
        self.solves += solves
        self._steps += 1

    def advance(
        self, base_positions: npt.ArrayLike, base_velocities: npt.ArrayLike, record_every: int = 1,
    ) -> Record:
        """Take one step per entry of the base arrays (states at the steps' ends) in one call.

        Returns a ``Record`` with ``samples + 1`` rows, ``samples = ceil(steps / record_every)``:
        row 0 is the state on entry, row j the state after step ``j * record_every``, the last
        row the state after the last step (also when ``record_every`` does not divide the
        steps). The kernel writes into these arrays directly, so recording costs their size and
        no more.
        """
        drive = np.ascontiguousarray(np.stack([np.asarray(base_positions, dtype=np.float64),
                                               np.asarray(base_velocities, dtype=np.float64)]))
        if drive.ndim != 2:
            raise ValueError(f"base arrays: got shape {drive.shape[1:]}; allowed: 1-D, equal length")
        if record_every < 1:
            raise ValueError(f"record_every = {record_every!r}: must be a positive integer")
        n_steps = drive.shape[1]
        rows = -(-n_steps // record_every) + 1
        rec = Record(position=np.empty((rows, self.n)), velocity=np.empty((rows, self.n)),
                     friction=np.empty((rows, self.n)),
                     stuck=np.empty((rows, self.n), dtype=np.bool_), energy=np.empty((rows, 3)))
        solves: int = self._run(self._x, self._state, self._par, self._sc, self._work, self._isc,
                                drive, self._t0, self._steps, int(record_every), rec.position, rec.velocity,
                                rec.friction, rec.stuck, rec.energy)
        if solves < 0:
            self._steps += -solves - 1
            raise SteppingError(
                f"friction pivoting did not converge at t = {self.time + self.dt:.9g} s "
                f"(dt = {self.dt:g} s)")
        self.solves += solves
        self._steps += n_steps
        return rec


    def clone(self) -> OnlineStepper:
        """An independent copy of this stepper in its current state (for running ahead of it)."""
        twin = copy.copy(self)
        for name in ("_x", "_state", "_isc", "_sc", "_work", "_drive1"):
            setattr(twin, name, getattr(self, name).copy())
        return twin

    def set_state(
        self, position: npt.ArrayLike, velocity: npt.ArrayLike, *, time: float, base_position: float,
        base_velocity: float, slip_direction: npt.ArrayLike | None = None,
        first_slip_time: npt.ArrayLike | None = None, friction: npt.ArrayLike | None = None,
    ) -> None:
        """Put the chain in a given state at ``time``, as if it had been stepped there.

        ``position``/``velocity``: displacements X [m] and rates [m/s] of the n ends;
        ``slip_direction``: the stick/slip partition (-1/+1 slipping towards -x/+x, 0 sticking;
        None: all sticking), which the next step starts from: it picks mu_s or mu_k and warm
        starts the pivoting, whose result does not depend on it otherwise;
        ``first_slip_time`` [s]: the record that ``first_slip_time`` and ``gross_slip_time``
        continue (None: no end has slipped yet); ``friction`` [N]: what ``friction`` reports until
        the next step (None: zeros). The energy flows are kept. A stepper of another dt takes
        the state of this one exactly, which is what a coarse look-ahead copy needs.
        """
        n = self.n
        f64 = np.float64

        def column(name: str, value: npt.ArrayLike | None, fill: float) -> FloatArray:
            a = np.full(n, fill) if value is None else np.asarray(value, dtype=f64)
            if a.shape != (n,):
                raise ValueError(f"{name}: got shape {a.shape}; allowed: ({n},), one value per end")
            return a

        x_u = column("position", position, 0.0)
        x_v = column("velocity", velocity, 0.0)
        first = column("first_slip_time", first_slip_time, math.nan)
        fric = column("friction", friction, 0.0)
        for name, values in (("position", x_u), ("velocity", x_v), ("friction", fric)):
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{name}: got a non-finite value; allowed: finite numbers")
        if not all(math.isfinite(v) for v in (time, base_position, base_velocity)):
            raise ValueError(f"time, base_position, base_velocity = {time!r}, {base_position!r}, "
                             f"{base_velocity!r}: must be finite")
        st = (np.zeros(n, dtype=np.int64) if slip_direction is None
              else np.asarray(slip_direction, dtype=np.int64))
        if st.shape != (n,) or not np.all(np.abs(st) <= 1):
            raise ValueError(f"slip_direction: got {st!r}; allowed: ({n},) values in -1, 0, +1")
        self._load_state(x_u, x_v, fric, first, st, float(time), float(base_position), float(base_velocity))

    def copy_state(self, src: OnlineStepper, *, time: float,
                   first_slip_time: npt.ArrayLike | None = None) -> None:
        """``set_state`` with the state of ``src``, a stepper of the same chain (of any dt), without
        the checks that its values passed when they were set: the look-ahead copies the present
        state at every refresh, and the checks were a third of that copy's cost.
        ``first_slip_time``: in place of ``src``'s (None: src's)."""
        n = self.n
        if src.n != n:
            raise ValueError(f"copy_state: a stepper of {src.n} ends into one of {n}")
        x = src._x
        first = x[:, X_FIRST] if first_slip_time is None else np.asarray(first_slip_time, dtype=np.float64)
        if first.shape != (n,):
            raise ValueError(f"first_slip_time: got shape {first.shape}; allowed: ({n},), one value per end")
        self._load_state(x[:, X_U], x[:, X_V], x[:, X_F], first, src._state[I_ST], float(time),
                         float(src._sc[S_S1]), float(src._sc[S_SD1]))

    def _load_state(self, x_u: FloatArray, x_v: FloatArray, fric: FloatArray, first: FloatArray,  # noqa: PLR0917
                    st: IntArray, time: float, base_position: float, base_velocity: float) -> None:
        n = self.n
        x, par, work, sc = self._x, self._par, self._work, self._sc
        x[:, X_U] = x_u
        x[:, X_V] = x_v
        x[:, X_F] = fric
        x[:, X_FIRST] = first
        self._state[I_ST] = st
        self._state[I_VIOL] = 0
        # The limits and Thomas factors of this partition, as _solve_segment forms them (the
        # common step reuses them without refactoring).
        rho = np.where(st == 0, par[:, P_RS], par[:, P_RK])
        work[:, W_RHO] = rho
        work[:, W_RSIG] = rho * st
        work[:, W_G] = 0.0
        work[:, W_E] = 0.0
        work[:, W_CP] = 0.0
        cp_prev = 0.0
        for i in np.flatnonzero(st != 0):
            a = par[i - 1, P_OFF] if (i > 0 and st[i - 1] != 0) else 0.0
            c = par[i, P_OFF] if (i < n - 1 and st[i + 1] != 0) else 0.0
            den = par[i, P_DIAG] - a * cp_prev if a != 0.0 else par[i, P_DIAG]
            g = 1.0 / den
            work[i, W_G] = g
            work[i, W_E] = a * g
            work[i, W_CP] = c * g
            cp_prev = c * g
        sc[S_RMAX] = max(0.0, float(np.max(rho)))
        unslipped = int(np.count_nonzero(np.isnan(first)))
        self._isc[K_UNSLIPPED] = unslipped
        sc[S_GROSS] = math.nan if unslipped else float(np.max(first))
        sc[S_S1] = base_position
        sc[S_SD1] = base_velocity
        self._t0 = time
        self._steps = 0
