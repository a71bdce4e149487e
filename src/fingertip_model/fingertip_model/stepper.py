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
partition, which is checked for consistency. Warm started from the previous step's partition
a step usually takes 1-2 solves.

Cost: A is constant for a fixed dt, so it is formed once, and the Thomas factors of the current
partition (with each row's limit rho and signed limit rho s, and the largest limit, which the
step's tolerance needs) are kept between steps; the common step, which keeps its partition, is
then three O(n) loops without a division (b fused with the forward sweep, the back sweep fused
with the check of the friction law, the state and energy update). The two sweeps are bound by
the latency of their recurrences, which hides b's force evaluation, so b stays in the forward
loop: formed in the update loop instead (itself bound by its issue rate, not by a latency), it
cost more there than it saved. Without damping in the chain the loops skip the damping terms,
which would add exact zeros. A sticking end splits the chain into
independent segments, so a pivot refactors and re-solves only the segments it touches: the
result is bitwise that of a full re-solve, at O(segment) cost.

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
from typing import Any, Final, Literal, NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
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


# Fields of the packed arrays the kernel works on (few arguments keep numba's dispatch cheap).
# x, par and work are end-major, ``x[i, _X_U]``: a loop then needs one base pointer per array
# rather than one per field (with a pointer per field, the loops that read ten or more fields
# spilled them out of the registers and reloaded them every row), and an end's
# fields share a cache line. The kernel indexes them as 2-D arrays rather than through views:
# in numba every view takes and drops a reference, a fixed cost per step that dominated small
# chains.
# x: the state the caller sees.
_X_U, _X_V, _X_F, _X_FIRST = 0, 1, 2, 3
# par: the chain, plus what is constant for a fixed dt and theta, computed once at
# construction: the products the step used to form per row, (1 - theta) c_l, dt c_b, dt c_l
# (the kernel's expressions multiply left to right, so these leave every result bitwise the
# same), A's diagonal and off-diagonal, the friction impulse limits dt mu F_n. The fields the
# update and forward loop reads come first, then those of the check.
_P_KB, _P_CB, _P_M, _P_DTCB, _P_DTCL, _P_CLV, _P_DIAG, _P_OFF = range(8)
_P_LS, _P_LK, _P_RS, _P_RK, _P_CL = 8, 9, 10, 11, 12
_N_PAR = 13
# state (int64): the partition (-1/+1 slipping towards -x/+x, 0 sticking); the partition at
# the start of the step and the mu_s promotion flag (valid for rows in the touched list);
# stamps (mark: rows flipped or promoted in the current batch; touch: rows flipped in this
# step); the violation flags, the violation list, the touched list and the segments re-solved.
_I_ST, _I_PREV, _I_PROM, _I_MARK, _I_TOUCH, _I_VIOL, _I_VLIST, _I_TLIST, _I_LO, _I_HI = range(10)
_N_STATE = 10
# isc (int64 scalars): pivot-batch stamp, step stamp, ends that have not slipped yet, whether
# the chain has any damping (0 skips the damping terms, which would only add exact zeros).
_K_BATCH, _K_STEP, _K_UNSLIPPED, _K_DAMPED = 0, 1, 2, 3
_N_ISC = 4
_S_KS, _S_DT, _S_TH, _S_S0, _S_S1, _S_SD0, _S_SD1, _S_T1, _S_GROSS = range(9)
# Accumulated energy [J]: work of the base, friction and damping dissipation.
_S_WORK, _S_DFRIC, _S_DDAMP = 9, 10, 11
# The largest impulse limit of the current partition, for the step's tolerance: it changes only
# where a row flips, so it is kept rather than formed in every step's forward loop.
_S_RMAX = 12
_N_SCALARS = 13
# work: b, the solution w (the forward sweep's dp first), the friction impulse, the Thomas
# factors of the current partition (g = 1 / pivot, e = (lower coupling) * g, all zero on
# sticking rows), rho times the slip direction (0 on sticking rows: the forward sweep's
# right-hand side term), the impulse limits rho (those of the current partition between steps;
# a step's mu_s promotions raise them until its end) and the factor cp = (upper coupling) * g
# (zero on sticking rows), which only the back sweep reads.
_W_B, _W_W, _W_IMP, _W_G, _W_E, _W_RSIG, _W_RHO, _W_CP = range(8)
_N_WORK = 8


def _violates(st: int, impulse: float, rho: float, w: float, diag: float, tol: float) -> int:  # noqa: PLR0917
    """1 where the friction law fails: a stuck end (st = 0) needs more impulse than its limit
    rho, or a slipping end moves against its slip direction st; 0 otherwise. Scalars only, so
    numba inlines it with no reference counting."""
    if st == 0:
        return 1 if abs(impulse) - rho > tol else 0
    return 1 if st * w * diag < -tol else 0


def _solve_segment(j: int, state: IntArray, stamp: int, par: FloatArray,
                   work: FloatArray) -> tuple[int, int]:
    """Refactor and re-solve the segment around row j; return its first and last row.

    Sticking ends decouple the chain: rows between two *anchors* (ends sticking now that were
    not flipped or promoted in this batch: ``|mark| != stamp``) depend on nothing outside, and
    the factors and solution everywhere else are still those of the current partition. So a
    pivot costs O(segment), not O(n), and gives bitwise what a full re-solve would. Pending
    rows met on the way are marked covered (``-stamp``) so that their own call is skipped.
    """
    n = state.shape[1]
    lo = j
    while lo > 0 and (state[_I_ST, lo - 1] != 0 or abs(state[_I_MARK, lo - 1]) == stamp):
        lo -= 1
    # Forward: factor (the Thomas recurrence on the slipping rows) and eliminate, up to the
    # next anchor.
    i = lo
    dp = 0.0
    cp_prev = 0.0
    while True:
        if state[_I_MARK, i] == stamp:
            state[_I_MARK, i] = -stamp
        si = state[_I_ST, i]
        if si == 0:
            gi = 0.0
            ei = 0.0
            ci = 0.0
            dp = 0.0
        else:
            a = par[i - 1, _P_OFF] if (i > 0 and state[_I_ST, i - 1] != 0) else 0.0
            c = par[i, _P_OFF] if (i < n - 1 and state[_I_ST, i + 1] != 0) else 0.0
            den = par[i, _P_DIAG] - a * cp_prev if a != 0.0 else par[i, _P_DIAG]
            gi = 1.0 / den
            ei = a * gi
            ci = c * gi
            dp = (work[i, _W_B] - work[i, _W_RHO] * si) * gi - ei * dp
        work[i, _W_G] = gi
        work[i, _W_E] = ei
        work[i, _W_CP] = ci
        work[i, _W_W] = dp
        cp_prev = ci
        if i == n - 1 or (state[_I_ST, i + 1] == 0 and abs(state[_I_MARK, i + 1]) != stamp):
            break
        i += 1
    hi = i
    w_next = 0.0
    for k in range(hi, lo - 1, -1):
        wk = 0.0 if state[_I_ST, k] == 0 else work[k, _W_W] - work[k, _W_CP] * w_next
        work[k, _W_W] = wk
        w_next = wk
    return lo, hi


def _resolve_pending(  # noqa: PLR0917 - numba helper on the packed rows
    count: int, state: IntArray, stamp: int, par: FloatArray, work: FloatArray, tol: float,
    nviol: int, nlist: int,
) -> tuple[int, int]:
    """Re-solve the segments around the rows ``vlist[:count]`` (marked ``stamp``), re-check them.

    Returns the new (number of violations, length of the violation list). The checks come
    after every segment is solved, because an anchor between two segments sees both; they
    append to the list at ``nlist``, which may overwrite the batch only after it was read.
    """
    n = state.shape[1]
    nseg = 0
    for q in range(count):
        j = state[_I_VLIST, q]
        if state[_I_MARK, j] != stamp:  # covered by an earlier segment of this batch
            continue
        lo, hi = _solve_segment(j, state, stamp, par, work)
        state[_I_LO, nseg] = lo
        state[_I_HI, nseg] = hi
        nseg += 1
    for q in range(nseg):
        for i in range(max(state[_I_LO, q] - 1, 0), min(state[_I_HI, q] + 1, n - 1) + 1):
            # The impulse and the friction law, as in the step's back sweep; a slipping row's
            # limit is rho (raised where this step promoted it to mu_s), which its solve used.
            wi = work[i, _W_W]
            si = state[_I_ST, i]
            if si != 0:
                r = work[i, _W_RHO] * si
            else:
                aw = 0.0
                if i > 0:
                    aw += par[i - 1, _P_OFF] * work[i - 1, _W_W]
                if i < n - 1:
                    aw += par[i, _P_OFF] * work[i + 1, _W_W]
                r = work[i, _W_B] - aw
            work[i, _W_IMP] = r
            new = _violates(si, r, work[i, _W_RHO], wi, par[i, _P_DIAG], tol)
            old = state[_I_VIOL, i]
            if new != old:
                nviol += new - old
                state[_I_VIOL, i] = new
                if new:
                    state[_I_VLIST, nlist] = i
                    nlist += 1
    # Drop rows that no longer violate (the list may hold them from before this batch).
    kept = 0
    for q in range(nlist):
        i = state[_I_VLIST, q]
        if state[_I_VIOL, i]:
            state[_I_VLIST, kept] = i
            kept += 1
    return nviol, kept


def _record(  # noqa: PLR0917 - numba helper on the packed rows
    j: int, x: FloatArray, state: IntArray, sc: FloatArray, position: FloatArray,
    velocity: FloatArray, friction: FloatArray, stuck: BoolArray, flows: FloatArray,
) -> None:
    """Write the current state into row j of the caller's record arrays."""
    for i in range(x.shape[0]):
        position[j, i] = x[i, _X_U]
        velocity[j, i] = x[i, _X_V]
        friction[j, i] = x[i, _X_F]
        stuck[j, i] = state[_I_ST, i] == 0
    flows[j, 0] = sc[_S_WORK]
    flows[j, 1] = sc[_S_DFRIC]
    flows[j, 2] = sc[_S_DDAMP]


def _back_and_check(state: IntArray, par: FloatArray, work: FloatArray, tol: float) -> int:
    """Back sweep of the cached factorisation, with every row's impulse and friction-law check.

    Lists the violating rows in ``state[_I_VLIST]`` (from the last row down), sets their
    violation flags and returns how many there are. The flags of all other rows are left as
    they are: zero, as every step ends with no violation. The back sweep is a recurrence
    (through slipping rows) whose latency bounds the loop, so the check of row k runs in the
    iteration that solves row k - 1, the last it needs, where it costs little more than the
    recurrence's wait. A function of its own: written out in the step loop with everything
    else, the loops compiled to slower code, which outweighs the ~20 ns a call costs per step.

    The impulse of a slipping row is its limit times its direction, rho s, exactly: that is the
    right-hand side its solve used. Only a sticking row needs b - A w (its w is zero, so only
    the couplings to its neighbours). Formed as b - A w on a slipping row too, it would carry
    the cancellation error of b - A w, up to eps |b| / rho relative: 5e-11 of the largest
    friction in a long chain with mu_s > mu_k, and noise instead of zero at mu = 0.
    """
    n = state.shape[1]
    nlist = 0
    w_next = 0.0  # w_{k+1}
    wk = 0.0
    if state[_I_ST, n - 1] != 0:
        wk = work[n - 1, _W_W] - work[n - 1, _W_CP] * w_next
    work[n - 1, _W_W] = wk
    for k in range(n - 1, -1, -1):
        w_prev = 0.0
        if k > 0:
            if state[_I_ST, k - 1] != 0:
                w_prev = work[k - 1, _W_W] - work[k - 1, _W_CP] * wk
            work[k - 1, _W_W] = w_prev
        sk = state[_I_ST, k]
        if sk != 0:
            r = work[k, _W_RSIG]
        else:
            aw = 0.0
            if k > 0:
                aw += par[k - 1, _P_OFF] * w_prev
            if k < n - 1:
                aw += par[k, _P_OFF] * w_next
            r = work[k, _W_B] - aw
        work[k, _W_IMP] = r
        if _violates(sk, r, work[k, _W_RHO], wk, par[k, _P_DIAG], tol):
            state[_I_VIOL, k] = 1
            state[_I_VLIST, nlist] = k
            nlist += 1
        w_next = wk
        wk = w_prev
    return nlist


def _run_kernel(  # noqa: PLR0917 - a numba kernel takes its packed arrays positionally
    x: FloatArray, state: IntArray, par: FloatArray, sc: FloatArray, work: FloatArray,
    isc: IntArray, drive: FloatArray, t0: float, steps_done: int, stride: int,
    position: FloatArray, velocity: FloatArray, friction: FloatArray, stuck: BoolArray,
    flows: FloatArray,
) -> int:
    """Take one step per column of ``drive`` (s and s' at the ends of the steps) in place.

    Returns the total number of linear solves, or -(1 + steps done) if pivoting failed.

    ``x`` rows: displacement, velocity, mean friction over the step, first-slip time.
    ``state``, ``par``, ``work``, ``isc``: see the row constants above; on entry
    ``state[_I_ST]`` is the previous step's partition (the warm start, which also picks mu_s
    or mu_k) and ``work``'s factors are that partition's.
    ``sc``: k_s, dt, theta, s(t), s(t + dt), s'(t), s'(t + dt), t + dt, gross-slip time, then
    the accumulated work of the base, friction and damping dissipation (these use the
    theta-point state, so the discrete balance closes to round-off for theta = 1/2 and the
    residual measures the scheme's numerical dissipation for theta > 1/2), then the largest
    impulse limit of the current partition.
    Record arrays (the caller's final arrays, nothing is copied afterwards): row 0 gets the
    state on entry, row j >= 1 the state after step ``j * stride`` and the last row the state
    after the last step, as far as they have rows (``OnlineStepper.step`` passes none).

    The common step keeps its partition: one loop builds b and runs the forward sweep with the
    cached factors (no division), ``_back_and_check`` runs the back sweep and checks the
    friction law in one loop, one loop updates the state and the energy flows; the damping
    terms are skipped for a chain without damping (``isc[_K_DAMPED]``), and the tolerance takes
    the largest impulse limit from ``sc[_S_RMAX]``, which only the rows flipped in a step
    update (all rows only where one that held it was lowered). Pivots re-solve only the
    segments they touch (``_resolve_pending``).
    The rest of the step is written out inside the loop rather than called: a numba call
    takes and drops a reference to every array argument, a fixed cost per step that
    dominated small chains.
    """
    n = x.shape[0]
    n_rec = position.shape[0]
    if n_rec > 0:
        _record(0, x, state, sc, position, velocity, friction, stuck, flows)
    total = 0
    j = 1
    last = drive.shape[1] - 1
    to_record = stride
    ks = sc[_S_KS]
    dt = sc[_S_DT]
    theta = sc[_S_TH]
    # For theta = 1 (backward Euler, the default) the terms in (1 - theta) vanish: ``full``
    # false skips them (adding an exact zero changes no value but the sign of a zero).
    full = theta != 1.0
    damped = isc[_K_DAMPED] != 0
    visc = full and damped  # the (1 - theta) c_l terms
    c_u = theta * (1.0 - theta) * dt
    c_v = 1.0 - theta
    th_dt = theta * dt
    inv_dt = 1.0 / dt
    for step in range(drive.shape[1]):
        sc[_S_S0] = sc[_S_S1]
        sc[_S_SD0] = sc[_S_SD1]
        sc[_S_S1] = drive[0, step]
        sc[_S_SD1] = drive[1, step]
        # t0 + (steps so far) dt, the same float whether the steps come one or many per call.
        sc[_S_T1] = t0 + (steps_done + step + 1) * sc[_S_DT]
        s_th = theta * sc[_S_S1] + (1.0 - theta) * sc[_S_S0]
        sd_th = theta * sc[_S_SD1] + (1.0 - theta) * sc[_S_SD0]
        # b = M V + dt [ -K (u + theta (1 - theta) dt V) + K_b s_th - (1 - theta) C V
        # + c_b sd_th ], fused with the forward sweep of the cached factorisation (dp goes
        # to w). Each end's u + theta (1 - theta) dt V is formed once and carried to its
        # neighbour, and so is each link's force: the left link's term of end i + 1 is
        # exactly minus the right link's term of end i (negation commutes with IEEE
        # rounding), so it is formed once. On sticking rows g = e = 0, so dp is a zero
        # there without a branch (its sign is never read: the back sweep writes w = 0).
        bmax = 0.0
        dp = 0.0
        link = 0.0
        uth = x[0, _X_U]
        if full:
            uth += c_u * x[0, _X_V]
        for i in range(n):
            vi = x[i, _X_V]
            sdr = sd_th - c_v * vi if full else sd_th
            fi = par[i, _P_KB] * (s_th - uth)
            if damped:
                fi += par[i, _P_CB] * sdr
            if i > 0:
                fi -= link
            uth_next = 0.0
            if i < n - 1:
                uth_next = x[i + 1, _X_U]
                if full:
                    uth_next += c_u * x[i + 1, _X_V]
                link = ks * (uth_next - uth)
                if visc:
                    link += par[i, _P_CLV] * (x[i + 1, _X_V] - vi)
                fi += link
            bi = par[i, _P_M] * vi + dt * fi
            work[i, _W_B] = bi
            dp = (bi - work[i, _W_RSIG]) * work[i, _W_G] - work[i, _W_E] * dp
            work[i, _W_W] = dp
            bmax = max(bmax, abs(bi))
            uth = uth_next
        # Violations below this impulse are round-off: the partition is then consistent.
        tol = 1e-12 * (bmax + sc[_S_RMAX]) + 1e-300
        nlist = _back_and_check(state, par, work, tol)
        nviol = nlist
        solves = 1
        max_solves = _MAX_PIVOTS_FACTOR * n + 16
        isc[_K_STEP] += 1
        step_stamp = isc[_K_STEP]
        ntouch = 0
        failed = False
        while True:
            best = n + 1
            fails = 0
            while nviol > 0:
                if solves >= max_solves:
                    failed = True
                    break
                # Block pivots while the number of violations falls, then single least-index
                # pivots (Judice-Pires), which cannot cycle for a P-matrix.
                if nviol < best:
                    best = nviol
                    fails = 0
                else:
                    fails += 1
                isc[_K_BATCH] += 1
                stamp = isc[_K_BATCH]
                nflip = nlist
                if fails > 3:
                    # The least-index violation goes to the front (a swap keeps the list whole).
                    q_first = 0
                    for q in range(1, nlist):
                        if state[_I_VLIST, q] < state[_I_VLIST, q_first]:
                            q_first = q
                    first = state[_I_VLIST, q_first]
                    state[_I_VLIST, q_first] = state[_I_VLIST, 0]
                    state[_I_VLIST, 0] = first
                    nflip = 1
                # Flip the pivots, vlist[:nflip]; the first flip of a row in this step records its
                # partition at the start of the step, for the mu_s rule below.
                for q in range(nflip):
                    i = state[_I_VLIST, q]
                    if state[_I_TOUCH, i] != step_stamp:
                        state[_I_TOUCH, i] = step_stamp
                        state[_I_PREV, i] = state[_I_ST, i]
                        state[_I_PROM, i] = 0
                        state[_I_TLIST, ntouch] = i
                        ntouch += 1
                    if state[_I_ST, i] == 0:
                        state[_I_ST, i] = 1 if work[i, _W_IMP] - work[i, _W_RHO] > tol else -1
                    else:
                        state[_I_ST, i] = 0
                    state[_I_MARK, i] = stamp
                nviol, nlist = _resolve_pending(nflip, state, stamp, par, work, tol, nviol, nlist)
                solves += 1
            if failed:
                break
            # Static friction for slipping ends that stopped or reversed within the step: only
            # ends flipped in this step can qualify.
            isc[_K_BATCH] += 1
            stamp = isc[_K_BATCH]
            npro = 0
            for q in range(ntouch):
                i = state[_I_TLIST, q]
                p = state[_I_PREV, i]
                if (p != 0 and state[_I_PROM, i] == 0 and state[_I_ST, i] != p
                        and par[i, _P_LS] > par[i, _P_LK]):
                    state[_I_PROM, i] = 1
                    work[i, _W_RHO] = par[i, _P_RS]
                    state[_I_MARK, i] = stamp
                    state[_I_VLIST, npro] = i
                    npro += 1
            if npro == 0:
                break
            # No violation is left (nviol == 0): vlist holds just the promoted rows (the batch),
            # and the re-check starts a new list (empty) over them once they have been read.
            nviol, nlist = _resolve_pending(npro, state, stamp, par, work, tol, 0, 0)
            solves += 1
        # Only the rows flipped in this step can have changed partition: they get the limits of
        # their new partition back (undoing the step's mu_s promotions), and they are the only
        # ones that can slip for the first time.
        # The kept largest limit follows from their new limits, unless a row that held it was
        # lowered: then it is formed again over all rows (a max is exact either way).
        t1 = sc[_S_T1]
        unslipped = isc[_K_UNSLIPPED]
        rmax0 = sc[_S_RMAX]
        rmax = rmax0
        lowered = False
        for q in range(ntouch):
            i = state[_I_TLIST, q]
            si = state[_I_ST, i]
            ri = par[i, _P_RS] if si == 0 else par[i, _P_RK]
            r_old = par[i, _P_RS] if state[_I_PREV, i] == 0 else par[i, _P_RK]
            if ri < r_old and r_old >= rmax0:
                lowered = True
            rmax = max(rmax, ri)
            work[i, _W_RHO] = ri
            work[i, _W_RSIG] = ri * si
            if si != 0 and math.isnan(x[i, _X_FIRST]):
                x[i, _X_FIRST] = t1
                unslipped -= 1
        isc[_K_UNSLIPPED] = unslipped
        if lowered:
            rmax = 0.0
            for i in range(n):
                rmax = max(rmax, work[i, _W_RHO])
        sc[_S_RMAX] = rmax
        if failed:
            # The flags must be zero on entry to the next step (see _back_and_check).
            for q in range(nlist):
                state[_I_VIOL, state[_I_VLIST, q]] = 0
            return -(1 + step)
        # Every stride-th step, and the last one (so a thinned record still ends at the end);
        # counted down, as a modulo would cost an integer division per step.
        to_record -= 1
        if to_record == 0:
            to_record = stride
        record = (to_record == stride or step == last) and j < n_rec
        # The state update and the energy flows in one pass. The theta-point velocity of the next
        # end is formed once and carried (the link damping needs both ends').
        ds = sc[_S_S1] - sc[_S_S0]
        d_work = 0.0
        dfric = 0.0
        ddamp = 0.0
        ddamp_links = 0.0  # its own sum: one dependent add per row and sum, not two
        vth = (1.0 - theta) * x[0, _X_V] + theta * work[0, _W_W] if full else work[0, _W_W]
        for i in range(n):
            vth_next = 0.0
            if i < n - 1:
                vth_next = work[i + 1, _W_W]
                if full:
                    vth_next = (1.0 - theta) * x[i + 1, _X_V] + theta * vth_next
            uth = x[i, _X_U] + th_dt * vth
            if damped:
                rel = sd_th - vth
                dtcb = par[i, _P_DTCB]
                d_work += ds * par[i, _P_KB] * (s_th - uth) + dtcb * rel * sd_th
                ddamp += dtcb * rel * rel
                if i < n - 1:
                    dv = vth_next - vth
                    ddamp_links += par[i, _P_DTCL] * dv * dv
            else:
                d_work += ds * par[i, _P_KB] * (s_th - uth)
            imp = work[i, _W_IMP]
            dfric += imp * vth
            x[i, _X_U] += dt * vth
            x[i, _X_V] = work[i, _W_W]
            x[i, _X_F] = imp * inv_dt
            vth = vth_next
        sc[_S_WORK] += d_work
        sc[_S_DFRIC] += dfric
        sc[_S_DDAMP] += ddamp + ddamp_links
        if unslipped == 0 and math.isnan(sc[_S_GROSS]):
            # t_A as result.gross_slip_time defines it: the last end's first slip.
            sc[_S_GROSS] = t1
        total += solves
        if record:
            # As _record, written out for the same reason as the step.
            for i in range(n):
                position[j, i] = x[i, _X_U]
                velocity[j, i] = x[i, _X_V]
                friction[j, i] = x[i, _X_F]
                stuck[j, i] = state[_I_ST, i] == 0
            flows[j, 0] = sc[_S_WORK]
            flows[j, 1] = sc[_S_DFRIC]
            flows[j, 2] = sc[_S_DDAMP]
            j += 1
    return total


_NUMBA_AVAILABLE = False
_JIT: dict[str, Any] = {}
try:  # numba is optional: without it the same kernel runs as plain Python.
    import numba
    from numba.extending import register_jitable

    # register_jitable keeps the helpers Python functions when called from Python and
    # compiles them into the caller when called from jitted code: one source for both
    # backends. No fastmath: it would reorder the sums and let results depend on the backend.
    _violates = register_jitable(_violates)
    _solve_segment = register_jitable(_solve_segment)
    _resolve_pending = register_jitable(_resolve_pending)
    _record = register_jitable(_record)
    _back_and_check = register_jitable(_back_and_check)
    _NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - numba is in the lock file
    pass


def _jitted() -> Any:
    """Compile the numba kernel, or load it from the on-disk cache, on first use."""
    if "run" not in _JIT:
        _JIT["run"] = numba.njit(cache=True, nogil=True)(_run_kernel)
    return _JIT["run"]


def numba_available() -> bool:
    """Whether the compiled backend can be used."""
    return _NUMBA_AVAILABLE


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
        if backend is None:
            backend = "numba" if _NUMBA_AVAILABLE else "python"
        if backend not in ("numba", "python"):
            raise ValueError(f"backend = {backend!r}: must be 'numba' or 'python'")
        if backend == "numba" and not _NUMBA_AVAILABLE:
            raise ValueError("backend = 'numba': numba is not importable here; use 'python'")
        self._run: Any = _jitted() if backend == "numba" else _run_kernel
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
        self._x = np.zeros((n, 4))
        self._x[:, _X_FIRST] = np.nan
        # The initial partition is all sticking, whose factors (work's g, e, cp) are zero.
        self._state = np.zeros((_N_STATE, n), dtype=np.int64)
        self._isc = np.zeros(_N_ISC, dtype=np.int64)
        self._isc[_K_UNSLIPPED] = n
        # Without any damping the kernel skips the damping terms (they would add exact zeros).
        self._isc[_K_DAMPED] = int(np.any(np.asarray(chain.bending_damping) != 0.0)
                                   or np.any(np.asarray(chain.link_damping) != 0.0))
        ks = float(chain.link_stiffness)
        par = np.zeros((n, _N_PAR))
        par[:, _P_M] = mass
        par[:, _P_KB] = kb
        par[:, _P_CB] = np.asarray(chain.bending_damping, dtype=f64)
        par[: n - 1, _P_CL] = np.asarray(chain.link_damping, dtype=f64)
        par[:, _P_LS] = float(chain.mu_s) * fn
        par[:, _P_LK] = float(chain.mu_k) * fn
        # A = M + theta dt C + theta^2 dt^2 K and rho = dt mu F_n are fixed for a fixed dt and
        # theta: formed once here, with the operations in the order the kernel used to do
        # them per step (so the values are bitwise those).
        th_dt = self.theta * self.dt
        th2_dt2 = th_dt * th_dt
        cl = par[: n - 1, _P_CL]
        c_row = par[:, _P_CB] + 0.0
        c_row[1:] += cl
        c_row[:-1] += cl
        k_row = kb.copy()
        k_row[1:] += ks
        k_row[:-1] += ks
        par[:, _P_DIAG] = mass + th_dt * c_row + th2_dt2 * k_row
        par[: n - 1, _P_OFF] = -(th_dt * cl + th2_dt2 * ks)
        par[:, _P_RS] = self.dt * par[:, _P_LS]
        par[:, _P_RK] = self.dt * par[:, _P_LK]
        par[:, _P_CLV] = (1.0 - self.theta) * par[:, _P_CL]
        par[:, _P_DTCB] = self.dt * par[:, _P_CB]
        par[:, _P_DTCL] = self.dt * par[:, _P_CL]
        self._par = par
        self._work = np.zeros((n, _N_WORK))
        # The limits of the initial partition, all sticking (rho = dt mu_s F_n, rho s = 0).
        self._work[:, _W_RHO] = par[:, _P_RS]
        self._sc = np.zeros(_N_SCALARS)
        self._sc[_S_KS] = ks
        self._sc[_S_DT] = self.dt
        self._sc[_S_TH] = self.theta
        self._sc[_S_S1] = float(base_position)
        self._sc[_S_SD1] = float(base_velocity)
        self._sc[_S_GROSS] = math.nan
        # As the kernel forms it, a max from 0 (the limits are finite and >= 0).
        self._sc[_S_RMAX] = max(0.0, float(np.max(par[:, _P_RS])))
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
        return np.array(self._x[:, _X_U], dtype=np.float64)

    @property
    def velocity(self) -> FloatArray:
        return np.array(self._x[:, _X_V], dtype=np.float64)

    @property
    def friction(self) -> FloatArray:
        """Mean friction force on each end over the last step [N]."""
        return np.array(self._x[:, _X_F], dtype=np.float64)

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
        return np.array(self._x[:, _X_FIRST], dtype=np.float64)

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

    # -- a given state (the online node: look-ahead copies, depth and mu changes) -----------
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
        x, par, work, sc = self._x, self._par, self._work, self._sc
        x[:, _X_U] = x_u
        x[:, _X_V] = x_v
        x[:, _X_F] = fric
        x[:, _X_FIRST] = first
        self._state[_I_ST] = st
        self._state[_I_VIOL] = 0
        # The limits and Thomas factors of this partition, as _solve_segment forms them (the
        # common step reuses them without refactoring).
        rho = np.where(st == 0, par[:, _P_RS], par[:, _P_RK])
        work[:, _W_RHO] = rho
        work[:, _W_RSIG] = rho * st
        work[:, _W_G] = 0.0
        work[:, _W_E] = 0.0
        work[:, _W_CP] = 0.0
        cp_prev = 0.0
        for i in np.flatnonzero(st != 0):
            a = par[i - 1, _P_OFF] if (i > 0 and st[i - 1] != 0) else 0.0
            c = par[i, _P_OFF] if (i < n - 1 and st[i + 1] != 0) else 0.0
            den = par[i, _P_DIAG] - a * cp_prev if a != 0.0 else par[i, _P_DIAG]
            g = 1.0 / den
            work[i, _W_G] = g
            work[i, _W_E] = a * g
            work[i, _W_CP] = c * g
            cp_prev = c * g
        sc[_S_RMAX] = max(0.0, float(np.max(rho)))
        unslipped = int(np.count_nonzero(np.isnan(first)))
        self._isc[_K_UNSLIPPED] = unslipped
        sc[_S_GROSS] = math.nan if unslipped else float(np.max(first))
        sc[_S_S1] = float(base_position)
        sc[_S_SD1] = float(base_velocity)
        self._t0 = float(time)
        self._steps = 0
