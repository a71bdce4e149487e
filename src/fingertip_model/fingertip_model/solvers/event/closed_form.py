"""One segment in closed form: the free ends' state, the stuck ends' forces, the energy integrals.

Between events the free set and the slip directions are fixed, the stuck ends do not move and
the base moves on one affine piece s = s0 + w tau. The free ends then obey the linear ODE
y' = A y + b0 + b1 tau (y = [X_F, V_F]), solved as y = p0 + p1 tau + Vm exp(Lambda tau) c: the
affine particular solution p0 + p1 tau from K_FF alone, the modes from ``modes``. Energies are
integrated in closed form over the segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fingertip_model.base_motion import BaseMotion
from fingertip_model.solvers.event.modes import Mode, Spectral
from fingertip_model.solvers.event.system import ChainSystem, ComplexArray, FloatArray

__all__ = ["Segment", "energy_at", "modal", "open_segment", "state_at_end", "stuck_force_affine"]


@dataclass
class Segment:
    t0: float
    t1: float
    mode: Mode
    spec: Spectral
    sigma: FloatArray  # slip direction of each free end (0 for frictionless ends)
    x0: FloatArray  # full positions at t0 (stuck ends stay there)
    s0: float
    w: float
    p0: FloatArray
    p1: FloatArray
    c: ComplexArray
    c_half: ComplexArray  # c over spec.half, times the weights
    h: float = 0.0  # the segment's length [s], set when its end is found
    # (exp(lam_half h), y(h)) at the end, kept for the energy integration.
    end: tuple[ComplexArray, FloatArray] = (np.zeros((1, 0), dtype=np.complex128), np.zeros((1, 0)))
    # Work, friction and damping dissipation at t0: chained from the first segment on by the
    # first sample() (the run does not need them).
    energy0: tuple[float, float, float] | None = None


def _forcing(mode: Mode, sigma: FloatArray, x: FloatArray, s0: float,
             w: float) -> tuple[FloatArray, FloatArray]:
    f, st = mode.free, mode.stuck
    nf = len(f)
    acc0 = mode.minv_f * (-mode.k_fs @ x[st] + mode.kb_f * s0 + mode.cb_f * w
                          - sigma * mode.limk_f)
    acc1 = mode.minv_f * mode.kb_f * w
    b0 = np.concatenate([np.zeros(nf), acc0])
    b1 = np.concatenate([np.zeros(nf), acc1])
    return b0, b1


def open_segment(motion: BaseMotion, t0: float, mode: Mode, spec: Spectral,  # noqa: PLR0917
                 sigma: FloatArray, x: FloatArray, v: FloatArray) -> Segment:
    """The segment that starts at t0 in state (x, v), free set ``mode``, slip directions sigma."""
    t_piece, s_piece, w = motion.piece(t0)
    s0 = s_piece + w * (t0 - t_piece)
    b0, b1 = _forcing(mode, sigma, x, s0, w)
    # The affine particular solution p0 + p1 tau, from K_FF alone: with y = [X; V],
    # K p1_X = M b1_V, p1_V = 0, p0_V = p1_X and K p0_X = M b0_V - C p1_X. (A^-1 of the
    # first-order matrix mixes blocks scaled 1 and K / M, ~1e7 apart on the paper chain, and
    # loses enough of p1 to leave an energy residual growing as t^2 where the ends follow the
    # base for seconds.)
    nf = len(mode.free)
    mass = 1.0 / mode.minv_f
    p1x = spec.k_inv @ (mass * b1[nf:])
    p0x = spec.k_inv @ (mass * b0[nf:] - mode.c_ff @ p1x)
    p1 = np.concatenate([p1x, np.zeros(nf)])
    p0 = np.concatenate([p0x, p1x])
    y0 = np.concatenate([x[mode.free], v[mode.free]])
    c = spec.vinv @ (y0 - p0)
    return Segment(t0=t0, t1=t0, mode=mode, spec=spec, sigma=sigma, x0=x.copy(), s0=s0, w=w,
                   p0=p0, p1=p1, c=c.astype(np.complex128),
                   c_half=np.asarray(c[spec.half] * spec.weight, dtype=np.complex128))


def stuck_force_affine(seg: Segment) -> tuple[FloatArray, FloatArray]:
    """The stuck ends' forces less the free ends' share: g0 + g1 tau."""
    st = seg.mode.stuck
    g0 = -seg.mode.k_ss @ seg.x0[st] + seg.mode.kb_s * seg.s0 + seg.mode.cb_s * seg.w
    g1 = seg.mode.kb_s * seg.w
    return g0, g1


def modal(seg: Segment, tau: FloatArray) -> tuple[ComplexArray, FloatArray]:
    """exp(lam_half tau) (len(tau), modes in half) and y(tau) (len(tau), 2 nF)."""
    # Over one mode of each conjugate pair, weighted (spec.half): half the exponentials.
    e = np.exp(np.multiply.outer(tau, seg.spec.lam_half))
    return e, np.asarray(seg.p0 + np.multiply.outer(tau, seg.p1)
                         + _real_product(e * seg.c_half, seg.spec.vec_half.T), dtype=np.float64)


def state_at_end(seg: Segment, tau: float, n: int) -> tuple[FloatArray, FloatArray]:
    """Every end's position and velocity at seg.t0 + tau; keeps the end for the energy."""
    x = seg.x0.copy()
    v = np.zeros(n)
    e, y = modal(seg, np.array([tau]))
    seg.end = (e, y)  # for the energy at the end, which the first sample integrates
    nf = len(seg.mode.free)
    x[seg.mode.free] = y[0, :nf]
    v[seg.mode.free] = y[0, nf:]
    return x, v


def _phi1(lam: ComplexArray, h: FloatArray) -> ComplexArray:
    """int_0^h exp(lam tau) dtau for every h (rows) and lam (columns), stable for small lam h."""
    z = np.multiply.outer(h, lam)
    hh = np.broadcast_to(np.asarray(h, dtype=np.float64)[..., None], z.shape)
    small = np.abs(z) < 1e-6
    safe = np.where(small, 1.0, z)
    out = np.where(small, hh * (1.0 + z / 2.0 + z * z / 6.0), hh * np.expm1(z) / safe)
    return np.asarray(out, dtype=np.complex128)


def _phi1_from(lam: ComplexArray, h: FloatArray, e: ComplexArray) -> ComplexArray:
    """int_0^h exp(lam tau) dtau from e = exp(lam h) (rows h, columns lam).

    (e - 1) / lam loses eps / |lam h| of relative accuracy to cancellation, so below
    |lam h| = 1e-2 the Taylor series (to the term in z^5, truncation under 2e-16) is used.
    """
    z = np.multiply.outer(h, lam)
    small = np.abs(z) < 1e-2
    out = np.asarray((e - 1.0) / np.where(lam == 0.0, 1.0, lam), dtype=np.complex128)
    if np.any(small):
        zs = z[small]
        hs = np.broadcast_to(h[:, None], z.shape)[small]
        out[small] = hs * (1.0 + zs * (1 / 2 + zs * (1 / 6 + zs * (1 / 24 + zs * (1 / 120 + zs / 720)))))
    return out


def _real_product(a: ComplexArray, b: ComplexArray) -> FloatArray:
    """Re(a @ b) as two real products: BLAS's real kernels, several times numpy's complex ones."""
    return np.asarray(a.real @ b.real - a.imag @ b.imag, dtype=np.float64)


def _phi2(lam: ComplexArray, h: FloatArray) -> ComplexArray:
    """int_0^h tau exp(lam tau) dtau for every h (rows) and lam (columns)."""
    z = np.multiply.outer(h, lam)
    hh = np.broadcast_to(np.asarray(h, dtype=np.float64)[..., None], z.shape)
    small = np.abs(z) < 1e-3
    safe = np.where(small, 1.0, z)
    big = hh * hh * (np.exp(z) * (z - 1.0) + 1.0) / (safe * safe)
    ser = hh * hh * (0.5 + z / 3.0 + z * z / 8.0 + z**3 / 30.0 + z**4 / 144.0)
    return np.asarray(np.where(small, ser, big), dtype=np.complex128)


def energy_at(system: ChainSystem, seg: Segment, h: FloatArray, e: ComplexArray, y_end: FloatArray
              ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Vectorised over h: the energy terms from the run's start to seg.t0 + h.

    ``e`` and ``y_end`` are ``modal(seg, h)``, which the caller has computed already.
    """
    mode, spec = seg.mode, seg.spec
    f, st = mode.free, mode.stuck
    nf = len(f)
    w = seg.w
    assert seg.energy0 is not None, "energies are chained in sample()"
    work0, fric0, damp0 = seg.energy0
    # int_0^h k_b . (s - X): each end's gap to the base is formed before it is integrated,
    # so that ends following the base (mu = 0, a chain in gross slip) do not cancel two
    # large integrals against each other.
    kb_int_gap = (float(mode.kb_s @ (seg.s0 - seg.x0[st])) * h
                  + float(np.sum(mode.kb_s)) * w * (h * h / 2.0))
    cb_dx = np.zeros_like(h)
    fric = np.zeros_like(h)
    phi1 = _phi1_from(spec.lam_half, h, e) if nf else np.zeros((len(h), 0), dtype=np.complex128)
    if nf:
        # The free ends' affine part, then the modes' (kb_modal = Vm_x' k_b,F).
        kb_int_gap = (kb_int_gap + float((seg.s0 - seg.p0[:nf]) @ mode.kb_f) * h
                      + float((w - seg.p1[:nf]) @ mode.kb_f) * (h * h / 2.0)
                      - _real_product(phi1, seg.c_half * spec.kb_modal[spec.half]))
        dxf = y_end[:, :nf] - seg.x0[f]
        cb_dx = dxf @ mode.cb_f
        fric = dxf @ (seg.sigma * mode.limk_f)
    work = w * (kb_int_gap + system.cb_sum * w * h - cb_dx)
    damp = np.zeros_like(h)
    if system.damped:
        damp = system.cb_sum * w * w * h - 2.0 * w * cb_dx
        if nf:
            q = mode.c_ff
            q0, q1 = seg.p0[nf:], seg.p1[nf:]
            damp = damp + float(q0 @ q @ q0) * h + float(q0 @ q @ q1) * h * h \
                + float(q1 @ q @ q1) * h**3 / 3.0
            wv = spec.vel_modal[:, spec.half]
            phi2 = _phi2(spec.lam_half, h)
            damp = damp + 2.0 * np.real((phi1 * seg.c_half) @ (wv.T @ (q @ q0))
                                        + (phi2 * seg.c_half) @ (wv.T @ (q @ q1)))
            lam_sum = np.add.outer(spec.lam, spec.lam).ravel()
            pair = _phi1(lam_sum, h)  # (m, (2nF)^2)
            coeff = (spec.q_vel_modal * np.outer(seg.c, seg.c)).ravel()
            damp = damp + np.real(pair @ coeff)
    return (np.asarray(work0 + work, dtype=np.float64), np.asarray(fric0 + fric, dtype=np.float64),
            np.asarray(damp0 + damp, dtype=np.float64))
