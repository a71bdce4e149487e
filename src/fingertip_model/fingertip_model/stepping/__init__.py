"""Fixed-step online solver of the cantilever chain: Moreau-Jean time stepping.

Why this scheme
---------------
The chain is stiff (link springs 1e2..1e8 times the bending springs; in the paper scene
k_s = 638 N/m against k_b ~ 2-4 N/m and m ~ 3e-5 kg, so the fastest mode is far above the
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
the latency of their recurrences, which hides b's force evaluation, so b belongs in the
forward loop; the update loop is bound by its issue rate instead and has no such slack.
Without damping in the chain the loops skip the damping terms, which would add exact zeros.
A sticking end splits the chain into independent segments, so a pivot refactors and re-solves
only the segments it touches: the result is bitwise that of a full re-solve, at O(segment) cost.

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

Where things are
----------------
* ``matrices``: the chain's constants for one step size (A, the impulse limits), packed;
* ``kernel``: the compiled unit, one file: the packed layout, the one-step friction problem
  (segment-wise Thomas solves, block principal pivoting) and the time loop;
* ``stepper``: :class:`OnlineStepper`, which keeps the state between calls, and its record.

``fingertip_model.stepper`` re-exports the public names; that is the import path to use.
"""


from fingertip_model._jit import Backend
from fingertip_model.stepping.matrices import ChainLike
from fingertip_model.stepping.stepper import OnlineStepper, Record, SteppingError, numba_available

__all__ = ["Backend", "ChainLike", "OnlineStepper", "Record", "SteppingError", "numba_available"]
