"""The stepper's compiled unit: the packed layout, the one-step friction problem, the time loop.

One file, because numba's on-disk cache is invalidated only by a change to the file that
defines the compiled function, and freezes the module constants it reads: the kernel, the
helpers it calls and the layout it indexes with must change together (see ``_jit``).

* Packed layout: the field indices of the arrays the kernel works on (``X_*``, ``P_*``, ...).
* One-step problem: the friction law of one step, ``A w = b - P`` with
  ``|P_i| <= rho_i`` and ``P_i = rho_i sign(w_i)`` where ``w_i != 0``, solved by block principal
  pivoting on the tridiagonal A. A sticking end splits the chain into independent segments,
  and a pivot refactors (Thomas) and re-solves only the segments it touches
  (``_solve_segment``, ``_resolve_pending``); the common step keeps its partition and needs only
  the back sweep with the check of the friction law (``_back_and_check``, ``_violates``).
* Time loop: :func:`run_kernel`, one step per column of the drive: the right-hand side b fused
  with the forward sweep, the pivoting loop, the mu_s rule, the state and energy update and the
  online bookkeeping (first slip, gross slip, the record rows).

Every function here is plain Python as well; ``backend="python"`` runs exactly this code.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import numpy.typing as npt

from fingertip_model._jit import jitable

__all__ = ["run_kernel"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

# A step that needs more linear solves than this many per end (plus 16) has failed to pivot.
_MAX_PIVOTS_FACTOR: Final = 4


# ------------------------------------------------------------------ packed layout
# Fields of the packed arrays the kernel works on (few arguments keep numba's dispatch cheap).
# x, par and work are end-major, ``x[i, X_U]``: a loop then needs one base pointer per array
# rather than one per field (with a pointer per field, the loops that read ten or more fields
# spill them out of the registers and reload them every row), and an end's fields share a
# cache line. The kernel indexes them as 2-D arrays rather than through views: in numba every
# view takes and drops a reference, a fixed cost per step that would dominate small chains.
# x: the state the caller sees.
X_U, X_V, X_F, X_FIRST = 0, 1, 2, 3
# par: the chain, plus what is constant for a fixed dt and theta, computed once at
# construction (``matrices.pack``): the per-row products (1 - theta) c_l, dt c_b, dt c_l
# (the kernel's expressions multiply left to right, so formed beforehand they give every
# result bitwise as formed in the step), A's diagonal and off-diagonal, the friction impulse
# limits dt mu F_n. The fields the update and forward loop reads come first, then those of the
# check.
P_KB, P_CB, P_M, P_DTCB, P_DTCL, P_CLV, P_DIAG, P_OFF = range(8)
P_LS, P_LK, P_RS, P_RK, P_CL = 8, 9, 10, 11, 12
N_PAR = 13
# state (int64): the partition (-1/+1 slipping towards -x/+x, 0 sticking); the partition at
# the start of the step and the mu_s promotion flag (valid for rows in the touched list);
# stamps (mark: rows flipped or promoted in the current batch; touch: rows flipped in this
# step); the violation flags, the violation list, the touched list and the segments re-solved.
I_ST, I_PREV, I_PROM, I_MARK, I_TOUCH, I_VIOL, I_VLIST, I_TLIST, I_LO, I_HI = range(10)
N_STATE = 10
# isc (int64 scalars): pivot-batch stamp, step stamp, ends that have not slipped yet, whether
# the chain has any damping (0 skips the damping terms, which would only add exact zeros).
K_BATCH, K_STEP, K_UNSLIPPED, K_DAMPED = 0, 1, 2, 3
N_ISC = 4
S_KS, S_DT, S_TH, S_S0, S_S1, S_SD0, S_SD1, S_T1, S_GROSS = range(9)
# Accumulated energy [J]: work of the base, friction and damping dissipation.
S_WORK, S_DFRIC, S_DDAMP = 9, 10, 11
# The largest impulse limit of the current partition, for the step's tolerance: it changes only
# where a row flips, so it is kept rather than formed in every step's forward loop.
S_RMAX = 12
N_SCALARS = 13
# work: b, the solution w (the forward sweep's dp first), the friction impulse, the Thomas
# factors of the current partition (g = 1 / pivot, e = (lower coupling) * g, all zero on
# sticking rows), rho times the slip direction (0 on sticking rows: the forward sweep's
# right-hand side term), the impulse limits rho (those of the current partition between steps;
# a step's mu_s promotions raise them until its end) and the factor cp = (upper coupling) * g
# (zero on sticking rows), which only the back sweep reads.
W_B, W_W, W_IMP, W_G, W_E, W_RSIG, W_RHO, W_CP = range(8)
N_WORK = 8


# ------------------------------------------------------------------ one-step problem
@jitable
def _violates(st: int, impulse: float, rho: float, w: float, diag: float, tol: float) -> int:  # noqa: PLR0917
    """1 where the friction law fails: a stuck end (st = 0) needs more impulse than its limit
    rho, or a slipping end moves against its slip direction st; 0 otherwise. Scalars only, so
    numba inlines it with no reference counting."""
    if st == 0:
        return 1 if abs(impulse) - rho > tol else 0
    return 1 if st * w * diag < -tol else 0


@jitable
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
    while lo > 0 and (state[I_ST, lo - 1] != 0 or abs(state[I_MARK, lo - 1]) == stamp):
        lo -= 1
    # Forward: factor (the Thomas recurrence on the slipping rows) and eliminate, up to the
    # next anchor.
    i = lo
    dp = 0.0
    cp_prev = 0.0
    while True:
        if state[I_MARK, i] == stamp:
            state[I_MARK, i] = -stamp
        si = state[I_ST, i]
        if si == 0:
            gi = 0.0
            ei = 0.0
            ci = 0.0
            dp = 0.0
        else:
            a = par[i - 1, P_OFF] if (i > 0 and state[I_ST, i - 1] != 0) else 0.0
            c = par[i, P_OFF] if (i < n - 1 and state[I_ST, i + 1] != 0) else 0.0
            den = par[i, P_DIAG] - a * cp_prev if a != 0.0 else par[i, P_DIAG]
            gi = 1.0 / den
            ei = a * gi
            ci = c * gi
            dp = (work[i, W_B] - work[i, W_RHO] * si) * gi - ei * dp
        work[i, W_G] = gi
        work[i, W_E] = ei
        work[i, W_CP] = ci
        work[i, W_W] = dp
        cp_prev = ci
        if i == n - 1 or (state[I_ST, i + 1] == 0 and abs(state[I_MARK, i + 1]) != stamp):
            break
        i += 1
    hi = i
    w_next = 0.0
    for k in range(hi, lo - 1, -1):
        wk = 0.0 if state[I_ST, k] == 0 else work[k, W_W] - work[k, W_CP] * w_next
        work[k, W_W] = wk
        w_next = wk
    return lo, hi


@jitable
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
        j = state[I_VLIST, q]
        if state[I_MARK, j] != stamp:  # covered by an earlier segment of this batch
            continue
        lo, hi = _solve_segment(j, state, stamp, par, work)
        state[I_LO, nseg] = lo
        state[I_HI, nseg] = hi
        nseg += 1
    for q in range(nseg):
        for i in range(max(state[I_LO, q] - 1, 0), min(state[I_HI, q] + 1, n - 1) + 1):
            # The impulse and the friction law, as in the step's back sweep; a slipping row's
            # limit is rho (raised where this step promoted it to mu_s), which its solve used.
            wi = work[i, W_W]
            si = state[I_ST, i]
            if si != 0:
                r = work[i, W_RHO] * si
            else:
                aw = 0.0
                if i > 0:
                    aw += par[i - 1, P_OFF] * work[i - 1, W_W]
                if i < n - 1:
                    aw += par[i, P_OFF] * work[i + 1, W_W]
                r = work[i, W_B] - aw
            work[i, W_IMP] = r
            new = _violates(si, r, work[i, W_RHO], wi, par[i, P_DIAG], tol)
            old = state[I_VIOL, i]
            if new != old:
                nviol += new - old
                state[I_VIOL, i] = new
                if new:
                    state[I_VLIST, nlist] = i
                    nlist += 1
    # Drop rows that no longer violate (the list may hold them from before this batch).
    kept = 0
    for q in range(nlist):
        i = state[I_VLIST, q]
        if state[I_VIOL, i]:
            state[I_VLIST, kept] = i
            kept += 1
    return nviol, kept


@jitable
def _back_and_check(state: IntArray, par: FloatArray, work: FloatArray, tol: float) -> int:
    """Back sweep of the cached factorisation, with every row's impulse and friction-law check.

    Lists the violating rows in ``state[I_VLIST]`` (from the last row down), sets their
    violation flags and returns how many there are. The flags of all other rows are left as
    they are: zero, as every step ends with no violation. The back sweep is a recurrence
    (through slipping rows) whose latency bounds the loop, so the check of row k runs in the
    iteration that solves row k - 1, the last it needs, where it costs little more than the
    recurrence's wait. A function of its own: written out in the step loop with everything
    else, the loops compile to slower code, which outweighs the ~20 ns a call costs per step.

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
    if state[I_ST, n - 1] != 0:
        wk = work[n - 1, W_W] - work[n - 1, W_CP] * w_next
    work[n - 1, W_W] = wk
    for k in range(n - 1, -1, -1):
        w_prev = 0.0
        if k > 0:
            if state[I_ST, k - 1] != 0:
                w_prev = work[k - 1, W_W] - work[k - 1, W_CP] * wk
            work[k - 1, W_W] = w_prev
        sk = state[I_ST, k]
        if sk != 0:
            r = work[k, W_RSIG]
        else:
            aw = 0.0
            if k > 0:
                aw += par[k - 1, P_OFF] * w_prev
            if k < n - 1:
                aw += par[k, P_OFF] * w_next
            r = work[k, W_B] - aw
        work[k, W_IMP] = r
        if _violates(sk, r, work[k, W_RHO], wk, par[k, P_DIAG], tol):
            state[I_VIOL, k] = 1
            state[I_VLIST, nlist] = k
            nlist += 1
        w_next = wk
        wk = w_prev
    return nlist


# ------------------------------------------------------------------ time loop
@jitable
def _record(  # noqa: PLR0917 - numba helper on the packed rows
    j: int, x: FloatArray, state: IntArray, sc: FloatArray, position: FloatArray,
    velocity: FloatArray, friction: FloatArray, stuck: BoolArray, flows: FloatArray,
) -> None:
    """Write the current state into row j of the caller's record arrays."""
    for i in range(x.shape[0]):
        position[j, i] = x[i, X_U]
        velocity[j, i] = x[i, X_V]
        friction[j, i] = x[i, X_F]
        stuck[j, i] = state[I_ST, i] == 0
    flows[j, 0] = sc[S_WORK]
    flows[j, 1] = sc[S_DFRIC]
    flows[j, 2] = sc[S_DDAMP]


def run_kernel(  # noqa: PLR0917 - a numba kernel takes its packed arrays positionally
    x: FloatArray, state: IntArray, par: FloatArray, sc: FloatArray, work: FloatArray,
    isc: IntArray, drive: FloatArray, t0: float, steps_done: int, stride: int,
    position: FloatArray, velocity: FloatArray, friction: FloatArray, stuck: BoolArray,
    flows: FloatArray,
) -> int:
    """Take one step per column of ``drive`` (s and s' at the ends of the steps) in place.

    Returns the total number of linear solves, or -(1 + steps done) if pivoting failed.

    ``x`` rows: displacement, velocity, mean friction over the step, first-slip time.
    ``state``, ``par``, ``work``, ``isc``: see the row constants above; on entry
    ``state[I_ST]`` is the previous step's partition (the warm start, which also picks mu_s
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
    terms are skipped for a chain without damping (``isc[K_DAMPED]``), and the tolerance takes
    the largest impulse limit from ``sc[S_RMAX]``, which only the rows flipped in a step
    update (all rows only where one that held it was lowered). Pivots re-solve only the
    segments they touch (``_resolve_pending``).
    The rest of the step is written out inside the loop rather than called: a numba call
    takes and drops a reference to every array argument, a fixed cost per step that would
    dominate small chains.
    """
    n = x.shape[0]
    n_rec = position.shape[0]
    if n_rec > 0:
        _record(0, x, state, sc, position, velocity, friction, stuck, flows)
    total = 0
    j = 1
    last = drive.shape[1] - 1
    to_record = stride
    ks = sc[S_KS]
    dt = sc[S_DT]
    theta = sc[S_TH]
    # For theta = 1 (backward Euler, the default) the terms in (1 - theta) vanish: ``full``
    # false skips them (adding an exact zero changes no value but the sign of a zero).
    full = theta != 1.0
    damped = isc[K_DAMPED] != 0
    visc = full and damped  # the (1 - theta) c_l terms
    c_u = theta * (1.0 - theta) * dt
    c_v = 1.0 - theta
    th_dt = theta * dt
    inv_dt = 1.0 / dt
    for step in range(drive.shape[1]):
        sc[S_S0] = sc[S_S1]
        sc[S_SD0] = sc[S_SD1]
        sc[S_S1] = drive[0, step]
        sc[S_SD1] = drive[1, step]
        # t0 + (steps so far) dt, the same float whether the steps come one or many per call.
        sc[S_T1] = t0 + (steps_done + step + 1) * sc[S_DT]
        s_th = theta * sc[S_S1] + (1.0 - theta) * sc[S_S0]
        sd_th = theta * sc[S_SD1] + (1.0 - theta) * sc[S_SD0]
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
        uth = x[0, X_U]
        if full:
            uth += c_u * x[0, X_V]
        for i in range(n):
            vi = x[i, X_V]
            sdr = sd_th - c_v * vi if full else sd_th
            fi = par[i, P_KB] * (s_th - uth)
            if damped:
                fi += par[i, P_CB] * sdr
            if i > 0:
                fi -= link
            uth_next = 0.0
            if i < n - 1:
                uth_next = x[i + 1, X_U]
                if full:
                    uth_next += c_u * x[i + 1, X_V]
                link = ks * (uth_next - uth)
                if visc:
                    link += par[i, P_CLV] * (x[i + 1, X_V] - vi)
                fi += link
            bi = par[i, P_M] * vi + dt * fi
            work[i, W_B] = bi
            dp = (bi - work[i, W_RSIG]) * work[i, W_G] - work[i, W_E] * dp
            work[i, W_W] = dp
            bmax = max(bmax, abs(bi))
            uth = uth_next
        # Violations below this impulse are round-off: the partition is then consistent.
        tol = 1e-12 * (bmax + sc[S_RMAX]) + 1e-300
        nlist = _back_and_check(state, par, work, tol)
        nviol = nlist
        solves = 1
        max_solves = _MAX_PIVOTS_FACTOR * n + 16
        isc[K_STEP] += 1
        step_stamp = isc[K_STEP]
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
                isc[K_BATCH] += 1
                stamp = isc[K_BATCH]
                nflip = nlist
                if fails > 3:
                    # The least-index violation goes to the front (a swap keeps the list whole).
                    q_first = 0
                    for q in range(1, nlist):
                        if state[I_VLIST, q] < state[I_VLIST, q_first]:
                            q_first = q
                    first = state[I_VLIST, q_first]
                    state[I_VLIST, q_first] = state[I_VLIST, 0]
                    state[I_VLIST, 0] = first
                    nflip = 1
                # Flip the pivots, vlist[:nflip]; the first flip of a row in this step records its
                # partition at the start of the step, for the mu_s rule below.
                for q in range(nflip):
                    i = state[I_VLIST, q]
                    if state[I_TOUCH, i] != step_stamp:
                        state[I_TOUCH, i] = step_stamp
                        state[I_PREV, i] = state[I_ST, i]
                        state[I_PROM, i] = 0
                        state[I_TLIST, ntouch] = i
                        ntouch += 1
                    if state[I_ST, i] == 0:
                        state[I_ST, i] = 1 if work[i, W_IMP] - work[i, W_RHO] > tol else -1
                    else:
                        state[I_ST, i] = 0
                    state[I_MARK, i] = stamp
                nviol, nlist = _resolve_pending(nflip, state, stamp, par, work, tol, nviol, nlist)
                solves += 1
            if failed:
                break
            # Static friction for slipping ends that stopped or reversed within the step: only
            # ends flipped in this step can qualify.
            isc[K_BATCH] += 1
            stamp = isc[K_BATCH]
            npro = 0
            for q in range(ntouch):
                i = state[I_TLIST, q]
                p = state[I_PREV, i]
                if (p != 0 and state[I_PROM, i] == 0 and state[I_ST, i] != p
                        and par[i, P_LS] > par[i, P_LK]):
                    state[I_PROM, i] = 1
                    work[i, W_RHO] = par[i, P_RS]
                    state[I_MARK, i] = stamp
                    state[I_VLIST, npro] = i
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
        t1 = sc[S_T1]
        unslipped = isc[K_UNSLIPPED]
        rmax0 = sc[S_RMAX]
        rmax = rmax0
        lowered = False
        for q in range(ntouch):
            i = state[I_TLIST, q]
            si = state[I_ST, i]
            ri = par[i, P_RS] if si == 0 else par[i, P_RK]
            r_old = par[i, P_RS] if state[I_PREV, i] == 0 else par[i, P_RK]
            if ri < r_old and r_old >= rmax0:
                lowered = True
            rmax = max(rmax, ri)
            work[i, W_RHO] = ri
            work[i, W_RSIG] = ri * si
            if si != 0 and math.isnan(x[i, X_FIRST]):
                x[i, X_FIRST] = t1
                unslipped -= 1
        isc[K_UNSLIPPED] = unslipped
        if lowered:
            rmax = 0.0
            for i in range(n):
                rmax = max(rmax, work[i, W_RHO])
        sc[S_RMAX] = rmax
        if failed:
            # The flags must be zero on entry to the next step (see _back_and_check).
            for q in range(nlist):
                state[I_VIOL, state[I_VLIST, q]] = 0
            return -(1 + step)
        # Every stride-th step, and the last one (so a thinned record still ends at the end);
        # counted down, as a modulo would cost an integer division per step.
        to_record -= 1
        if to_record == 0:
            to_record = stride
        record = (to_record == stride or step == last) and j < n_rec
        # The state update and the energy flows in one pass. The theta-point velocity of the next
        # end is formed once and carried (the link damping needs both ends').
        ds = sc[S_S1] - sc[S_S0]
        d_work = 0.0
        dfric = 0.0
        ddamp = 0.0
        ddamp_links = 0.0  # its own sum: one dependent add per row and sum, not two
        vth = (1.0 - theta) * x[0, X_V] + theta * work[0, W_W] if full else work[0, W_W]
        for i in range(n):
            vth_next = 0.0
            if i < n - 1:
                vth_next = work[i + 1, W_W]
                if full:
                    vth_next = (1.0 - theta) * x[i + 1, X_V] + theta * vth_next
            uth = x[i, X_U] + th_dt * vth
            if damped:
                rel = sd_th - vth
                dtcb = par[i, P_DTCB]
                d_work += ds * par[i, P_KB] * (s_th - uth) + dtcb * rel * sd_th
                ddamp += dtcb * rel * rel
                if i < n - 1:
                    dv = vth_next - vth
                    ddamp_links += par[i, P_DTCL] * dv * dv
            else:
                d_work += ds * par[i, P_KB] * (s_th - uth)
            imp = work[i, W_IMP]
            dfric += imp * vth
            x[i, X_U] += dt * vth
            x[i, X_V] = work[i, W_W]
            x[i, X_F] = imp * inv_dt
            vth = vth_next
        sc[S_WORK] += d_work
        sc[S_DFRIC] += dfric
        sc[S_DDAMP] += ddamp + ddamp_links
        if unslipped == 0 and math.isnan(sc[S_GROSS]):
            # t_A as result.gross_slip_time defines it: the last end's first slip.
            sc[S_GROSS] = t1
        total += solves
        if record:
            # As _record, written out for the same reason as the step.
            for i in range(n):
                position[j, i] = x[i, X_U]
                velocity[j, i] = x[i, X_V]
                friction[j, i] = x[i, X_F]
                stuck[j, i] = state[I_ST, i] == 0
            flows[j, 0] = sc[S_WORK]
            flows[j, 1] = sc[S_DFRIC]
            flows[j, 2] = sc[S_DDAMP]
            j += 1
    return total
