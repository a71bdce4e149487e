# ruff: noqa: PLC0415 - siconos exists only in the system Python that runs this file
"""Siconos run of one chain, executed by the *system* Python (Debian's python3-siconos).

Standalone on purpose: it imports neither the project nor anything outside the standard
library, numpy and siconos, because it runs in an interpreter that has none of the project's
environment. It reads a JSON job (chain arrays, drag, step, theta) and writes an .npz with the
sampled trajectory and the CPU time of the stepping loop.

Model: one LagrangianLinearTIDS (M X'' + C X' + K X = K_b s(t) + C_b s'(t)) with, per end that
has a normal force, a LagrangianLinearTIR y = X_k under a RelayNSL. Moreau-Jean works with
impulses over the step, so the relay bounds are the friction impulse limits +-h mu F_n,k; the
one-step problem is Siconos' Relay (solved by its default pivoting solver).
"""

import json
import sys
import time

import numpy as np


def main(job_path: str, out_path: str) -> None:
    import siconos.kernel as sk
    import siconos.numerics as sn

    with open(job_path, encoding="utf-8") as fh:
        job = json.load(fh)
    mass = np.asarray(job["mass"], dtype=float)
    stiffness = np.asarray(job["stiffness"], dtype=float)
    damping = np.asarray(job["damping"], dtype=float)
    kb = np.asarray(job["bending_stiffness"], dtype=float)
    cb = np.asarray(job["bending_damping"], dtype=float)
    limit = np.asarray(job["limit"], dtype=float)
    v_drag = float(job["velocity"])
    h = float(job["dt"])
    theta = float(job["theta"])
    duration = float(job["duration"])
    max_samples = int(job.get("max_samples", 20000))
    n = mass.size

    ds = sk.LagrangianLinearTIDS(np.zeros(n), np.zeros(n), np.diag(mass))
    ds.setKPtr(stiffness)
    if np.any(damping != 0.0):
        ds.setCPtr(damping)
    nsds = sk.NonSmoothDynamicalSystem(0.0, duration)
    nsds.insertDynamicalSystem(ds)
    interactions = []
    # The SWIG wrappers may keep pointers into numpy buffers: every array handed to Siconos
    # stays referenced here for the whole run.
    keep_alive = [mass, stiffness, damping]
    for i in range(n):
        if limit[i] <= 0.0:
            continue  # no normal force: the end is free, no friction row
        row = np.zeros((1, n))
        row[0, i] = 1.0
        law = sk.RelayNSL(1, -limit[i] * h, limit[i] * h)
        # Moreau-Jean activates a Lagrangian interaction only while its predicted y <= 0 (it is
        # built for unilateral contact): the constant offset keeps y = X_k - 1e3 negative so
        # the friction row is always active; the velocity-level relay does not see it.
        offset = np.array([-1e3])
        relation = sk.LagrangianLinearTIR(row, offset)
        keep_alive.append(offset)
        keep_alive += [row, law, relation]
        inter = sk.Interaction(law, relation)
        nsds.link(inter, ds)
        interactions.append((i, inter))
    td = sk.TimeDiscretisation(0.0, h)
    osi = sk.MoreauJeanOSI(theta)
    osnspb = sk.Relay(int(job.get("relay_solver", sn.SICONOS_RELAY_LEMKE)))
    sim = sk.TimeStepping(nsds, td, osi, osnspb)

    steps = round(duration / h)
    stride = max(1, -(-steps // max_samples))
    rows = steps // stride + 1
    t_out = np.zeros(rows)
    x_out = np.zeros((rows, n))
    v_out = np.zeros((rows, n))
    f_out = np.zeros((rows, n))
    stuck_out = np.ones((rows, n), dtype=bool)
    first = np.full(n, np.nan)
    v_tol = 1e-9 * abs(v_drag) + 1e-300
    row_i = 0
    fext = np.zeros(n)
    cpu0 = time.process_time()
    for k in range(steps):
        t1 = (k + 1) * h
        # Forcing at the theta point of the step (the base moves at constant v).
        s_th = v_drag * (k * h + theta * h)
        fext[:] = kb * s_th + cb * v_drag
        ds.setFExtPtr(fext)
        sim.computeOneStep()
        vel = np.asarray(ds.velocity())
        moving = np.abs(vel) > v_tol
        new = moving & np.isnan(first)
        if new.any():
            first[new] = t1
        if (k + 1) % stride == 0:
            row_i += 1
            if row_i < rows:
                t_out[row_i] = t1
                x_out[row_i] = np.asarray(ds.q())
                v_out[row_i] = vel
                fr = np.zeros(n)
                for i, inter in interactions:
                    fr[i] = -float(inter.lambda_(1)[0]) / h
                free = limit <= 0.0
                fr[free] = 0.0
                f_out[row_i] = fr
                stuck_out[row_i] = ~moving
        sim.nextStep()
    cpu = time.process_time() - cpu0
    del keep_alive
    used = min(row_i, rows - 1) + 1
    np.savez(out_path, time=t_out[:used], position=x_out[:used], velocity=v_out[:used],
             friction=f_out[:used], stuck=stuck_out[:used], first_slip_time=first,
             cpu_s=np.array(cpu), steps=np.array(steps), stride=np.array(stride))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
