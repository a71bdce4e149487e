"""Fixed-step online solver of the cantilever chain: Moreau-Jean time stepping.

Why this scheme
---------------
The chain is stiff (link springs 1e2..1e8 times the bending springs; in the paper scene
k_s = 638 N/m against k_b ~ 2e-3 N/m and m ~ 3e-5 kg, so the fastest mode is far above the
1 kHz rate of the online node) and its friction is set-valued. An explicit scheme must
resolve the fastest mode (dt < 2 / omega_max) and turns Coulomb's law into
``mu F_n sign(v)``, which chatters. Moreau-Jean time stepping avoids both:

* the velocity at the end of the step, ``w``, is the unknown; forces are theta-averaged
  (theta in [0.5, 1]) so the linear part is A-stable for any dt, and for theta > 1/2 the
  unresolved modes are damped (theta = 1, the default, is L-stable and also makes the
  massless limit m -> 0 the exact incremental quasi-static problem, where theta = 1/2 would
  leave an undamped period-2 oscillation);
* friction is an impulse ``P`` over the step with ``P_i in dt mu F_n,i Sign(w_i)``: a
  sticking end has w_i = 0 exactly and carries any impulse up to the limit, so there is no
  chatter by construction.

Each step is then ``A w = b - P`` with ``A = M + theta dt C + theta^2 dt^2 K`` tridiagonal,
symmetric, positive definite and an M-matrix. With equal coefficients this is the
optimality condition of the strictly convex problem
``min 1/2 w'Aw - b'w + sum_i rho_i |w_i|``: the step has exactly one solution. In the dual
variable it is a box LCP with the P-matrix A^-1, so block principal pivoting with the
Judice-Pires safeguard (fall back to single least-index pivots, which terminate finitely
for P-matrices, when the number of violations stops falling) finds it *exactly*, not to a
tolerance: the result is the solution of the linear system for the final stick/slip
partition, which is checked for consistency. Each pivot costs one O(n) Thomas solve; warm
started from the previous step's partition it usually takes 1-2 solves.

With ``mu_s > mu_k`` an end that was sticking gets the limit ``mu_s F_n`` for the step in
which it breaks loose, an end that was slipping gets ``mu_k F_n``; if a slipping end stops or
reverses within the step, that end is re-solved with ``mu_s`` (it passed through zero
velocity, where static friction applies). The set of ends so promoted only grows, so this
terminates.

Online bookkeeping: time of first slip per end (end of the step in which the end first
slips), the gross-slip time t_A (the last end's first slip, as ``Result`` defines it) and
the energy flows (work of the base, friction and damping dissipation).

Cost per step is O(n) and memory O(n); the kernel is compiled with numba (``cache=True``)
when numba imports, and the same kernel runs as plain Python (``backend="python"``) for
comparison.
"""

from __future__ import annotations

import math
from typing import Any, Final, Literal, Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
Backend = Literal["numba", "python"]

# Return codes of the kernel (beyond the non-negative pivot count).
_MAX_PIVOTS_FACTOR: Final = 4


class ChainLike(Protocol):
    """What the stepper reads from a chain (``fingertip_model.chain.Chain`` provides it)."""

    @property
    def rest_position(self) -> FloatArray: ...
    @property
    def normal_force(self) -> FloatArray: ...
    @property
    def bending_stiffness(self) -> FloatArray: ...
    @property
    def mass(self) -> FloatArray: ...
    @property
    def bending_damping(self) -> FloatArray: ...
    @property
    def link_damping(self) -> FloatArray: ...
    @property
    def link_stiffness(self) -> float: ...
    @property
    def mu_s(self) -> float: ...
    @property
    def mu_k(self) -> float: ...


def _thomas(work: FloatArray, state: IntArray) -> None:
    """Solve A w = rhs (rows of ``work``) with the rows of sticking ends (state 0) fixed at 0.

    ``work[3]`` is A's diagonal, ``work[4]`` its off-diagonal (``off[i]`` couples i and i+1),
    ``work[5]`` the right-hand side, the solution goes to ``work[1]``, ``work[6:8]`` is scratch.
    A sticking end's row becomes the identity and its couplings are dropped, which leaves the
    principal sub-matrix of the slipping ends (SPD, so no pivoting is needed).
    """
    out = work[1]
    diag = work[3]
    off = work[4]
    rhs = work[5]
    cp = work[6]
    dp = work[7]
    n = diag.shape[0]
    for i in range(n):
        if state[i] == 0:
            cp[i] = 0.0
            dp[i] = 0.0
            continue
        a = off[i - 1] if (i > 0 and state[i - 1] != 0) else 0.0
        c = off[i] if (i < n - 1 and state[i + 1] != 0) else 0.0
        if a != 0.0:
            den = diag[i] - a * cp[i - 1]
            cp[i] = c / den
            dp[i] = (rhs[i] - a * dp[i - 1]) / den
        else:
            cp[i] = c / diag[i]
            dp[i] = rhs[i] / diag[i]
    out[n - 1] = dp[n - 1]
    for i in range(n - 2, -1, -1):
        out[i] = dp[i] - cp[i] * out[i + 1]


# Rows of the packed arrays the kernel works on (few arguments keep numba's dispatch cheap).
_X_U, _X_V, _X_F, _X_FIRST = 0, 1, 2, 3
_P_M, _P_KB, _P_CB, _P_CL, _P_LS, _P_LK = 0, 1, 2, 3, 4, 5
_S_KS, _S_DT, _S_TH, _S_S0, _S_S1, _S_SD0, _S_SD1, _S_T1, _S_GROSS = range(9)
# Accumulated energy [J]: work of the base, friction and damping dissipation.
_S_WORK, _S_DFRIC, _S_DDAMP = 9, 10, 11
_N_SCALARS = 12


def _step_kernel(
    x: FloatArray, state: IntArray, par: FloatArray, sc: FloatArray, work: FloatArray,
) -> int:
    """Advance one step in place; return the number of linear solves, or -1 if pivoting failed.

    ``x`` rows: displacement, velocity, mean friction over the step, first-slip time.
    ``state`` rows: partition (-1/+1 slipping towards -x/+x, 0 sticking; on entry the
    previous step's, used as warm start and to pick mu_s or mu_k), then two scratch rows.
    ``par`` rows: mass, k_b, c_b, link damping (padded to n), mu_s F_n, mu_k F_n.
    ``sc``: k_s, dt, theta, s(t), s(t + dt), s'(t), s'(t + dt), t + dt, gross-slip time, then
    the accumulated work of the base, friction and damping dissipation. These use the
    theta-point state, so the discrete balance closes to round-off for theta = 1/2 and the
    residual measures the scheme's numerical dissipation for theta > 1/2.
    ``work``: scratch of shape (9, n).
    """
    n = x.shape[1]
    u = x[_X_U]
    v = x[_X_V]
    friction = x[_X_F]
    first_slip = x[_X_FIRST]
    st_now = state[0]
    prev = state[1]
    promoted = state[2]
    mass = par[_P_M]
    kb = par[_P_KB]
    cb = par[_P_CB]
    cl = par[_P_CL]
    lim_s = par[_P_LS]
    lim_k = par[_P_LK]
    ks = sc[_S_KS]
    dt = sc[_S_DT]
    theta = sc[_S_TH]
    b = work[0]
    w = work[1]
    rho = work[2]
    diag = work[3]
    off = work[4]
    rhs = work[5]
    cp = work[6]
    imp = work[8]
    th_dt = theta * dt
    th2_dt2 = th_dt * th_dt
    s_th = theta * sc[_S_S1] + (1.0 - theta) * sc[_S_S0]
    sd_th = theta * sc[_S_SD1] + (1.0 - theta) * sc[_S_SD0]
    # b = M V + dt [ -K (u + theta (1 - theta) dt V) + K_b s_th - (1 - theta) C V + c_b sd_th ]
    c_u = theta * (1.0 - theta) * dt
    c_v = 1.0 - theta
    for i in range(n):
        ui = u[i] + c_u * v[i]
        fi = kb[i] * (s_th - ui) + cb[i] * (sd_th - c_v * v[i])
        ci = cb[i] + 0.0
        ki = kb[i]
        if i > 0:
            fi += ks * ((u[i - 1] + c_u * v[i - 1]) - ui) + cl[i - 1] * c_v * (v[i - 1] - v[i])
            ci += cl[i - 1]
            ki += ks
        if i < n - 1:
            fi += ks * ((u[i + 1] + c_u * v[i + 1]) - ui) + cl[i] * c_v * (v[i + 1] - v[i])
            ci += cl[i]
            ki += ks
        b[i] = mass[i] * v[i] + dt * fi
        diag[i] = mass[i] + th_dt * ci + th2_dt2 * ki
        if i < n - 1:
            off[i] = -(th_dt * cl[i] + th2_dt2 * ks)
        prev[i] = st_now[i]
        promoted[i] = 0
        rho[i] = dt * (lim_s[i] if st_now[i] == 0 else lim_k[i])
    bmax = 0.0
    rmax = 0.0
    for i in range(n):
        bmax = max(bmax, abs(b[i]))
        rmax = max(rmax, rho[i])
    # Violations below this impulse are round-off: the partition is then consistent.
    tol = 1e-12 * (bmax + rmax) + 1e-300
    solves = 0
    max_solves = _MAX_PIVOTS_FACTOR * n + 16
    while True:
        best = n + 1
        fails = 0
        while True:
            for i in range(n):
                rhs[i] = b[i] - rho[i] * st_now[i]
            _thomas(work, st_now)
            solves += 1
            # Impulse each end needs: b - A w (equal to rho * sign for slipping ends).
            nviol = 0
            first = -1
            for i in range(n):
                aw = diag[i] * w[i]
                if i > 0:
                    aw += off[i - 1] * w[i - 1]
                if i < n - 1:
                    aw += off[i] * w[i + 1]
                imp[i] = b[i] - aw
                st = st_now[i]
                viol = (abs(imp[i]) - rho[i] > tol) if st == 0 else (st * w[i] * diag[i] < -tol)
                if viol:
                    nviol += 1
                    if first < 0:
                        first = i
            if nviol == 0:
                break
            if solves >= max_solves:
                return -1
            # Block pivots while the number of violations falls, then single least-index
            # pivots (Judice-Pires), which cannot cycle for a P-matrix.
            if nviol < best:
                best = nviol
                fails = 0
            else:
                fails += 1
            single = fails > 3
            for i in range(n):
                if single and i != first:
                    continue
                st = st_now[i]
                if st == 0:
                    if imp[i] - rho[i] > tol:
                        st_now[i] = 1
                    elif -imp[i] - rho[i] > tol:
                        st_now[i] = -1
                elif st * w[i] * diag[i] < -tol:
                    st_now[i] = 0
        # Static friction for slipping ends that stopped or reversed within the step.
        again = False
        for i in range(n):
            if prev[i] != 0 and promoted[i] == 0 and st_now[i] != prev[i] and lim_s[i] > lim_k[i]:
                promoted[i] = 1
                rho[i] = dt * lim_s[i]
                again = True
        if not again:
            break
    t1 = sc[_S_T1]
    ds = sc[_S_S1] - sc[_S_S0]
    d_work = 0.0
    dfric = 0.0
    ddamp = 0.0
    all_slipped = True
    for i in range(n):
        if st_now[i] == 0:
            w[i] = 0.0
        elif math.isnan(first_slip[i]):
            first_slip[i] = t1
        if math.isnan(first_slip[i]):
            all_slipped = False
        # Reuse rhs/cp as the theta-point velocity and displacement.
        rhs[i] = (1.0 - theta) * v[i] + theta * w[i]
        cp[i] = u[i] + theta * dt * rhs[i]
    for i in range(n):
        vth = rhs[i]
        rel = sd_th - vth
        d_work += ds * kb[i] * (s_th - cp[i]) + dt * cb[i] * rel * sd_th
        ddamp += dt * cb[i] * rel * rel
        if i < n - 1:
            dv = rhs[i + 1] - vth
            ddamp += dt * cl[i] * dv * dv
        dfric += imp[i] * vth
        u[i] += dt * vth
        v[i] = w[i]
        friction[i] = imp[i] / dt
    sc[_S_WORK] += d_work
    sc[_S_DFRIC] += dfric
    sc[_S_DDAMP] += ddamp
    if all_slipped and math.isnan(sc[_S_GROSS]):
        # t_A as result.gross_slip_time defines it: the last end's first slip.
        sc[_S_GROSS] = t1
    return solves


def _run_kernel(  # noqa: PLR0917 - a numba kernel takes its packed arrays positionally
    x: FloatArray, state: IntArray, par: FloatArray, sc: FloatArray, work: FloatArray,
    drive: FloatArray, t_start: float, stride: int, rec: FloatArray, rec_e: FloatArray,
) -> int:
    """Many steps in one call: ``drive`` rows are s and s' at the ends of the steps.

    Records every ``stride``-th step into ``rec`` (samples, 4, n: displacement, velocity,
    friction, 1.0 where stuck) and ``rec_e`` (samples, 3: the energy flows). Returns the total
    number of linear solves, or -(1 + steps done) if a step failed.
    """
    n_steps = drive.shape[1]
    n = x.shape[1]
    dt = sc[_S_DT]
    total = 0
    j = 0
    for k in range(n_steps):
        sc[_S_S0] = sc[_S_S1]
        sc[_S_SD0] = sc[_S_SD1]
        sc[_S_S1] = drive[0, k]
        sc[_S_SD1] = drive[1, k]
        sc[_S_T1] = t_start + (k + 1) * dt
        solves = _step_kernel(x, state, par, sc, work)
        if solves < 0:
            return -(1 + k)
        total += solves
        if (k + 1) % stride == 0:
            for i in range(n):
                rec[j, 0, i] = x[_X_U, i]
                rec[j, 1, i] = x[_X_V, i]
                rec[j, 2, i] = x[_X_F, i]
                rec[j, 3, i] = 1.0 if state[0, i] == 0 else 0.0
            rec_e[j, 0] = sc[_S_WORK]
            rec_e[j, 1] = sc[_S_DFRIC]
            rec_e[j, 2] = sc[_S_DDAMP]
            j += 1
    return total


_NUMBA_AVAILABLE = False
_JIT: dict[str, Any] = {}
try:  # numba is optional: without it the same kernel runs as plain Python.
    import numba
    from numba.extending import register_jitable

    # register_jitable keeps _thomas a Python function when called from Python and compiles
    # it into the caller when called from jitted code: one source for both backends.
    _thomas = register_jitable(_thomas)
    _step_kernel = register_jitable(_step_kernel)
    _NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - numba is in the lock file
    pass


def _jitted(name: str) -> Any:
    """Compile a numba kernel, or load it from the on-disk cache, on first use."""
    if name not in _JIT:
        fn = _step_kernel if name == "step" else _run_kernel
        _JIT[name] = numba.njit(cache=True, nogil=True)(fn)
    return _JIT[name]


def numba_available() -> bool:
    """Whether the compiled backend can be used."""
    return _NUMBA_AVAILABLE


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
        if backend is None:
            backend = "numba" if _NUMBA_AVAILABLE else "python"
        if backend not in ("numba", "python"):
            raise ValueError(f"backend = {backend!r}: must be 'numba' or 'python'")
        if backend == "numba" and not _NUMBA_AVAILABLE:
            raise ValueError("backend = 'numba': numba is not importable here; use 'python'")
        self._kernel: Any = _jitted("step") if backend == "numba" else _step_kernel
        self._run: Any = _jitted("run") if backend == "numba" else _run_kernel
        self.backend: Backend = backend
        self.dt = float(dt)
        self.theta = float(theta)
        f64 = np.float64
        mass = np.asarray(chain.mass, dtype=f64)
        n = mass.shape[0]
        if n < 1:
            raise ValueError("chain has no cantilever in contact: nothing to step")
        kb = np.asarray(chain.bending_stiffness, dtype=f64)
        if np.any(mass < 0.0) or np.any(kb <= 0.0):
            raise ValueError("chain needs masses >= 0 and bending stiffnesses > 0")
        fn = np.asarray(chain.normal_force, dtype=f64)
        self.rest_position = np.array(chain.rest_position, dtype=f64)
        self._x = np.zeros((4, n))
        self._x[_X_FIRST] = np.nan
        self._state = np.zeros((3, n), dtype=np.int64)
        self._par = np.zeros((6, n))
        self._par[_P_M] = mass
        self._par[_P_KB] = kb
        self._par[_P_CB] = np.asarray(chain.bending_damping, dtype=f64)
        self._par[_P_CL, : n - 1] = np.asarray(chain.link_damping, dtype=f64)
        self._par[_P_LS] = float(chain.mu_s) * fn
        self._par[_P_LK] = float(chain.mu_k) * fn
        self._work = np.zeros((9, n))
        self._sc = np.zeros(_N_SCALARS)
        self._sc[_S_KS] = float(chain.link_stiffness)
        self._sc[_S_DT] = self.dt
        self._sc[_S_TH] = self.theta
        self._sc[_S_S1] = float(base_position)
        self._sc[_S_SD1] = float(base_velocity)
        self._sc[_S_GROSS] = math.nan
        self._t0 = float(time)
        self._steps = 0
        self.solves = 0  # total linear solves, a measure of pivoting effort

    # -- state ----------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self._x.shape[1])

    @property
    def time(self) -> float:
        return self._t0 + self._steps * self.dt

    @property
    def position(self) -> FloatArray:
        """Displacement of each free end from its rest position [m] (a copy)."""
        return np.array(self._x[_X_U], dtype=np.float64)

    @property
    def velocity(self) -> FloatArray:
        return np.array(self._x[_X_V], dtype=np.float64)

    @property
    def friction(self) -> FloatArray:
        """Mean friction force on each end over the last step [N]."""
        return np.array(self._x[_X_F], dtype=np.float64)

    @property
    def stuck(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self._state[0] == 0)

    @property
    def slip_direction(self) -> IntArray:
        """-1/+1 for ends slipping towards -x/+x, 0 for sticking ends."""
        return np.array(self._state[0], dtype=np.int64)

    @property
    def first_slip_time(self) -> FloatArray:
        """Time of the end of the step in which each end first slipped [s], NaN if never."""
        return np.array(self._x[_X_FIRST], dtype=np.float64)

    @property
    def gross_slip_time(self) -> float:
        """t_A: the first-slip time of the last end to slip [s], NaN until every end has slipped."""
        return float(self._sc[_S_GROSS])

    @property
    def base_position(self) -> float:
        return float(self._sc[_S_S1])

    @property
    def base_velocity(self) -> float:
        return float(self._sc[_S_SD1])

    @property
    def energy_flows(self) -> tuple[float, float, float]:
        """Accumulated (work of the base, friction dissipation, damping dissipation) [J]."""
        sc = self._sc
        return float(sc[_S_WORK]), float(sc[_S_DFRIC]), float(sc[_S_DDAMP])

    # -- stepping ---------------------------------------------------------------------------
    def step(self, base_position: float, base_velocity: float) -> None:
        """Advance one step ``dt`` to the base state (position [m], velocity [m/s]) at t + dt."""
        sc = self._sc
        sc[_S_S0] = sc[_S_S1]
        sc[_S_SD0] = sc[_S_SD1]
        sc[_S_S1] = base_position
        sc[_S_SD1] = base_velocity
        sc[_S_T1] = self._t0 + (self._steps + 1) * self.dt
        solves: int = self._kernel(self._x, self._state, self._par, sc, self._work)
        if solves < 0:
            raise SteppingError(
                f"friction pivoting did not converge at t = {self.time:.9g} s (dt = {self.dt:g} s)")
        self.solves += solves
        self._steps += 1

    def advance(
        self, base_positions: npt.ArrayLike, base_velocities: npt.ArrayLike, record_every: int = 1,
    ) -> tuple[FloatArray, FloatArray]:
        """Take one step per entry of the base arrays (states at the steps' ends) in one call.

        Returns ``(rec, energy)``: ``rec`` (samples, 4, n) holds displacement, velocity,
        friction and 1.0 where stuck after every ``record_every``-th step, ``energy``
        (samples, 3) the accumulated work, friction and damping dissipation there.
        """
        drive = np.ascontiguousarray(np.stack([np.asarray(base_positions, dtype=np.float64),
                                               np.asarray(base_velocities, dtype=np.float64)]))
        if drive.ndim != 2:
            raise ValueError(f"base arrays: got shape {drive.shape[1:]}; allowed: 1-D, equal length")
        if record_every < 1:
            raise ValueError(f"record_every = {record_every!r}: must be a positive integer")
        n_steps = drive.shape[1]
        rec = np.zeros((n_steps // record_every, 4, self.n))
        rec_e = np.zeros((n_steps // record_every, 3))
        t_start = self._t0 + self._steps * self.dt
        solves: int = self._run(self._x, self._state, self._par, self._sc, self._work, drive,
                                t_start, int(record_every), rec, rec_e)
        if solves < 0:
            self._steps += -solves - 1
            raise SteppingError(
                f"friction pivoting did not converge at t = {self.time + self.dt:.9g} s "
                f"(dt = {self.dt:g} s)")
        self.solves += solves
        self._steps += n_steps
        return rec, rec_e
