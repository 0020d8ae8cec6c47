"""Peer baseline: the full-order (unstructured) H2 optimum on z2, from a Riccati equation in multiprecision.

The unconstrained H2 problem on z2 alone, any controller of any order from the
measurements to the actuators, is the lower bound for the structured,
fixed-order design (which must also meet the H-infinity bound on z1).

Why one Riccati equation, not two.  Whatever a controller does, z2 = P11 w +
P12 Q P21 w with Q stable (Youla, P stable), so z2 is the error of a causal
estimate of -P11 w from y: no controller beats the optimal estimator.  And
u4 -> z2 = -W_x p_x has no zero in the open right half-plane (checked), so the
products of it with a stable Q are dense in H2 (an outer function is cyclic:
Beurling's theorem) and u4 alone approaches the estimator.  The infimum over
controllers is therefore the H2 optimal *estimation* error of z2 from y:
``trace(C1 Y C1')`` with Y the stabilising solution of the filter Riccati
equation (Zhou, Doyle and Glover, *Robust and Optimal Control*, 1996,
section 14.5, output estimation).  The control Riccati equation only says how
fast a cheap (D12 = 0) controller approaches it; the infimum is not attained
by a proper controller, and any realised one costs more.

The design plant also holds the actuation delay as a first-order Pade factor,
an all-pass A_p with a zero at +2/tau; then u4 -> z2 = A_p O with O outer, and
the infimum adds the anticausal part of A_p~ P11 to the estimation error of its
causal part (:func:`_z2_infimum`).  Both limits are checked against h2syn's
controller as its control penalty goes to zero (``tests/test_riccati.py``).

Why multiprecision.  In double precision both python-control's ``h2syn``
(SLICOT SB10HD: "X-Riccati not solved") and SciPy's Schur solver fail on P, and
so did our own split, Newton-refined double solve (an estimator gain of 4e22 in
P's units and a covariance with negative trace): P's noise inputs span
B1 ~ 2e8 against sensor floors D21 ~ 1e-5 and its poles go from 1e-4 Hz to
5 kHz.  Here the Hamiltonian's matrix sign function (Newton iteration with
norm scaling, Roberts 1971 and Byers 1987) runs in 256-bit binary arithmetic
(python-flint's arb matrices, each step rounded to its midpoint), after a
structural reduction to the states the noise reaches and z2 or y see.  The
residual of the Riccati equation, computed in the same precision, is
returned and checked.

Examples
--------
>>> import numpy as np
>>> X, residual = care_multiprecision(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]))
>>> round(float(X[0, 0]), 12), residual < 1e-30   # -2x - x^2 + 1 = 0
(0.414213562373, True)
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from offline_opt.plant.genplant import GeneralizedPlant, lft_matrices
from offline_opt.statespace import StateSpace, structurally_reached

U_THETA, U_X = 7, 9  #: columns of u2 and u4 in P's inputs
N_W = 6
PREC_BITS = 256


def _flint():
    try:
        import flint
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ImportError("the Riccati baseline needs python-flint (pip install python-flint)") from exc
    return flint


_reached = structurally_reached  # the zero-pattern search (offline_opt.statespace)


def _arb(M):
    return _flint().arb_mat(np.atleast_2d(np.asarray(M, dtype=float)).tolist())


def _eye(n: int, value: float = 1.0):
    return _flint().arb_mat(n, n, [value if i == j else 0 for i in range(n) for j in range(n)])


def _to_numpy(M) -> np.ndarray:
    return np.array([[float(v.mid()) for v in row] for row in M.tolist()])


def _inv(Z):
    """Z^-1 in floating point at the context's precision (arb's certified inverse widens the balls)."""
    Zi = Z.mid().solve(_eye(Z.nrows()), algorithm="approx")
    if not np.all(np.isfinite(_to_numpy(Zi))):
        raise np.linalg.LinAlgError("a singular matrix in the sign iteration: an eigenvalue on the imaginary axis")
    return Zi.mid()


def _sign(H, prec_bits: int, max_steps: int = 200):
    """sign(H) by the scaled Newton iteration Z <- (c Z + (c Z)^-1) / 2, c = sqrt(|Z^-1| / |Z|)."""
    tol = 2.0 ** (-prec_bits / 2)
    Z = H
    for _ in range(max_steps):
        Zi = _inv(Z)
        nz, nzi = np.abs(_to_numpy(Z)).sum(), np.abs(_to_numpy(Zi)).sum()
        c = _flint().arb(float(np.sqrt(nzi / nz)))
        Z_next = ((Z * c + Zi * (1 / c)) * _flint().arb(0.5)).mid()
        change = np.abs(_to_numpy(Z_next - Z)).sum() / np.abs(_to_numpy(Z_next)).sum()
        Z = Z_next
        if change < tol:
            return ((Z + _inv(Z)) * _flint().arb(0.5)).mid()  # quadratic: one step more is converged
    raise np.linalg.LinAlgError(f"the sign iteration did not converge in {max_steps} steps")


@contextmanager
def _precision(bits: int):
    flint = _flint()
    old = flint.ctx.prec
    flint.ctx.prec = bits
    try:
        yield flint
    finally:
        flint.ctx.prec = old


def care_multiprecision(A, G, Q, prec_bits: int = PREC_BITS) -> tuple[np.ndarray, float]:
    """Stabilising X of A'X + XA - X G X + Q = 0 (G, Q symmetric), and its relative residual.

    A, G, Q: arrays, or python-flint ``arb_mat`` (to keep digits computed upstream).  The
    residual is ||A'X + XA - XGX + Q|| over the largest of its terms, in ``prec_bits``
    arithmetic.  Raises ``LinAlgError`` if the Hamiltonian has eigenvalues on the imaginary axis.
    """
    with _precision(prec_bits) as flint:
        Aa, Ga, Qa = (m if isinstance(m, flint.arb_mat) else _arb(m) for m in (A, G, Q))
        n = Aa.nrows()
        H = _block([[Aa, -Ga], [-Qa, -Aa.transpose()]])
        W = _sign(H, prec_bits)
        I = _eye(n)
        W11, W12, W21, W22 = (_sub(W, r, c, n) for r, c in ((0, 0), (0, 1), (1, 0), (1, 1)))
        M, N = _block([[W12], [W22 + I]]), _block([[W11 + I], [W21]])  # M X = -N (Byers)
        Mt = M.transpose()
        X = ((Mt * M).mid().solve((-(Mt * N)).mid(), algorithm="approx")).mid()
        X = ((X + X.transpose()) * flint.arb(0.5)).mid()
        AX, XGX = Aa.transpose() * X, X * Ga * X
        res = _to_numpy((AX + AX.transpose() - XGX + Qa).mid())
        scale = max(np.abs(_to_numpy(m)).max() for m in (AX, XGX, Qa))
        return _to_numpy(X), float(np.abs(res).max() / scale)


def _block(rows):
    flint = _flint()
    nr = [r[0].nrows() for r in rows]
    nc = [m.ncols() for m in rows[0]]
    out = flint.arb_mat(sum(nr), sum(nc))
    r0 = 0
    for row, h in zip(rows, nr):
        c0 = 0
        for m, w in zip(row, nc):
            for i in range(h):
                for j in range(w):
                    out[r0 + i, c0 + j] = m[i, j]
            c0 += w
        r0 += h
    return out


def _sub(M, r: int, c: int, n: int):
    out = _flint().arb_mat(n, n)
    for i in range(n):
        for j in range(n):
            out[i, j] = M[r * n + i, c * n + j]
    return out


def h2_estimation_infimum(A, B1, C1, C2, D21, prec_bits: int = PREC_BITS) -> dict:
    """min over causal estimators of ||z - z_hat||_2, z = C1 x, from y = C2 x + D21 w (x' = Ax + B1 w).

    ``sqrt(trace(C1 Y C1'))`` with Y the filter Riccati solution, the noise cross term
    B1 D21' taken out first.  Needs A stable on the states that are kept and D21 D21' invertible.
    """
    keep = _reached(A, B1) & _reached(A.T, np.vstack([C1, C2]).T)
    A, B1, C1, C2 = A[np.ix_(keep, keep)], B1[keep], C1[:, keep], C2[:, keep]
    Ry = D21 @ D21.T
    if np.linalg.matrix_rank(Ry) < Ry.shape[0]:
        raise ValueError("D21 D21' is singular: a measurement without noise of its own")
    with _precision(prec_bits):
        # the cross term B1 D21' taken out, in the working precision (G and Q must stay symmetric)
        Aa, B1a, C2a, Da = _arb(A), _arb(B1), _arb(C2), _arb(D21)
        Ri = _arb(Ry).inv()
        Aj = (Aa - B1a * Da.transpose() * Ri * C2a).mid()
        Bj = (B1a - B1a * Da.transpose() * Ri * Da).mid()
        G, Q = (C2a.transpose() * Ri * C2a).mid(), (Bj * Bj.transpose()).mid()
        # the dual: Aj Y + Y Aj' - Y C2' Ry^-1 C2 Y + Bj Bj' = 0
        Y, residual = care_multiprecision(Aj.transpose(), G, Q, prec_bits)
    cost_sq = float(np.trace(C1 @ Y @ C1.T))
    if not residual < 1e-20 or not cost_sq >= 0:
        raise np.linalg.LinAlgError(f"the filter Riccati solution is not accurate (residual {residual:.2g})")
    return {"cost": float(np.sqrt(cost_sq)), "states": int(keep.sum()), "residual": residual}


def _check_cheap_control_applies(P: StateSpace, gp: GeneralizedPlant, delay_s: float,
                                 actuation: StateSpace | None = None) -> None:
    """P stable, z2 free of the blending inputs u1 and u3, and u4 -> z2 outer but for the delay's zero.

    ``actuation``: the SISO u4 -> x path the bound relies on (default the ISI's diagonal p_x).  u2
    may reach z2 (the coupled design plant): no controller beats the estimation bound whatever it
    does with u2, and u4 alone approaches it.
    """
    poles = gp.poles() if P is gp.ss else P.poles()  # block by block (accurate)
    if not np.max(poles.real) < 0:
        raise ValueError("the infimum is the estimation bound only for a stable plant")
    others = [c for c in range(N_W, P.B.shape[1]) if c not in (U_X, U_THETA)]
    reach = _reached(P.A, P.B[:, others])
    if np.any(P.C[1, reach] != 0) or np.any(P.D[1, others] != 0):
        raise ValueError("z2 depends on a blending input")
    path = gp.blocks["p_x"] if actuation is None else actuation
    zeros = np.concatenate([gp.fits["W_x"].zeros, gp.weight_alpha.zeros, _siso_zeros(path)])
    if delay_s > 0:  # the Pade delay's own zero at +2 / tau is the all-pass factor, taken out exactly
        a = 2.0 / delay_s
        zeros = np.delete(zeros, np.argmin(np.abs(zeros - a))) if np.min(np.abs(zeros - a)) < 1e-6 * a else zeros
    rhp = zeros[zeros.real > 1e-9 * np.maximum(1.0, np.abs(zeros))]
    if rhp.size:
        raise ValueError(f"u4 -> z2 has a right-half-plane zero other than a declared delay's (at "
                         f"{rhp[0]:.4g} rad/s): the estimation bound is not the infimum")


def _theta_closed_actuation(gp: GeneralizedPlant, k_theta: StateSpace) -> StateSpace:
    """u4 -> x on the coupled ISI with u2 = K_theta theta (noise off), for the x-loop bound's check."""
    pc = gp.blocks["p_coupled"]  # inputs [u4, u2], outputs [x, theta]
    neg = StateSpace(pc.A, pc.B, -pc.C, -pc.D)  # x and theta = -p u: z = x, y = theta, w = u4, u = u2
    return StateSpace(*lft_matrices(neg, k_theta.A, k_theta.B, k_theta.C, k_theta.D, 1))


def _siso_zeros(sys: StateSpace) -> np.ndarray:
    """Finite transmission zeros of a SISO system (the Rosenbrock pencil's finite eigenvalues)."""
    import scipy.linalg as sl

    n = sys.nstates
    M = np.block([[sys.A, sys.B], [sys.C, sys.D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    ev = sl.eigvals(M, N)
    return ev[np.isfinite(ev)]


def _z2_infimum(A, B1, C1, C2, D21, delay_s: float, prec_bits: int) -> dict:
    """Infimum on z2 when u4 -> z2 = (1 - s tau/2) / (1 + s tau/2) O(s), O outer (tau = ``delay_s``, 0: none).

    With the all-pass factor A_p, ||P11 + A_p O Q P21|| = ||A_p~ P11 + O Q P21|| (A_p~ is an isometry
    on L2).  With a = 2 / tau, A_p~ P11 = 2 a P11(a) / (a - s) (anticausal, energy 2 a |P11(a)|^2)
    plus C1 (sI - A)^-1 (aI - A)^-1 (aI + A) B1 (causal): the estimation problem of that signal,
    whose states are a second copy of A driven by the Cayley-transformed B1.
    """
    if delay_s <= 0:
        return h2_estimation_infimum(A, B1, C1, C2, D21, prec_bits)
    a = 2.0 / delay_s
    target = _reached(A.T, C1.T)  # only what z2 sees needs the second copy
    At, B1t, C1t = A[np.ix_(target, target)], B1[target], C1[:, target]
    with _precision(prec_bits):
        n = At.shape[0]
        I = _eye(n, a)
        Aa, Ba, Ca = _arb(At), _arb(B1t), _arb(C1t)
        MinvB = (I - Aa).mid().solve(Ba, algorithm="approx")
        p11_a = _to_numpy(Ca * MinvB)
        B_cayley = _to_numpy((I - Aa).mid().solve(((I + Aa) * Ba).mid(), algorithm="approx"))
    anticausal_sq = float(2 * a * np.sum(p11_a ** 2))
    m = A.shape[0]
    A2 = np.block([[At, np.zeros((n, m))], [np.zeros((m, n)), A]])
    r = h2_estimation_infimum(A2, np.vstack([B_cayley, B1]), np.hstack([C1t, np.zeros((1, m))]),
                              np.hstack([np.zeros((C2.shape[0], n)), C2]), D21, prec_bits)
    return r | {"cost": float(np.sqrt(anticausal_sq + r["cost"] ** 2)), "anticausal_cost": float(np.sqrt(anticausal_sq))}


def full_order_h2(gp: GeneralizedPlant, delay_s: float = 0.0, prec_bits: int = PREC_BITS) -> dict:
    """The full-order H2 infimum on z2 of ``gp``, the controller seeing all four measurements.

    ``delay_s``: the Pade actuation delay that ``gp`` was built with (the design plant), 0 for none.

    Examples
    --------
    >>> from offline_opt.models.configuration import load_configuration
    >>> from offline_opt.plant.genplant import build_generalized_plant
    >>> r = full_order_h2(build_generalized_plant(load_configuration("omnisens")))  # doctest: +SKIP
    >>> r["h2_cost"], r["estimator_states"]  # doctest: +SKIP
    (48.39..., 69)
    """
    P = gp.ss
    _check_cheap_control_applies(P, gp, delay_s)
    r = _z2_infimum(P.A, P.B[:, :N_W], P.C[1:2], P.C[2:], P.D[2:, :N_W], delay_s, prec_bits)
    return {"h2_cost": r["cost"], "estimator_states": r["states"], "residual": r["residual"],
            "measurements": ["y1", "y2", "y3", "y4"], "delay_s": delay_s}


def x_loop_h2(gp: GeneralizedPlant, filters: list[StateSpace], delay_s: float = 0.0,
              prec_bits: int = PREC_BITS) -> dict:
    """The H2 infimum on z2 over x controllers of any order from y3 and y4, the design's theta loop closed.

    The information our x loop has (a blend and K_x are one controller from y3, y4 to u4, of
    any transfer function when the orders are free), so its cost against this says what the
    fixed orders give away.  ``filters`` = [H_theta, K_theta, H_x, K_x] in P's units.
    """
    from offline_opt.statespace import block_diag

    P = gp.ss
    _check_cheap_control_applies(P, gp, delay_s, _theta_closed_actuation(gp, filters[1]) if gp.coupled else None)
    rows = [0, 1, 4, 5, 2, 3]  # z1 z2 y3 y4 | y1 y2
    cols = list(range(N_W)) + [8, 9, 6, 7]  # w, u3 u4 | u1 u2
    Pp = StateSpace(P.A, P.B[:, cols], P.C[rows], P.D[np.ix_(rows, cols)])
    K = block_diag(filters[0], filters[1])
    Pt = StateSpace(*lft_matrices(Pp, K.A, K.B, K.C, K.D, 2))  # inputs w, u3, u4; outputs z1, z2, y3, y4
    if not np.max(Pt.poles().real) < 0:
        raise ValueError("the design's theta loop is not stable")
    r = _z2_infimum(Pt.A, Pt.B[:, :N_W], Pt.C[1:2], Pt.C[2:], Pt.D[2:, :N_W], delay_s, prec_bits)
    return {"h2_cost": r["cost"], "estimator_states": r["states"], "residual": r["residual"],
            "measurements": ["y3", "y4"], "delay_s": delay_s}


def acausal_h2(gp: GeneralizedPlant, f_hz: np.ndarray | None = None) -> float:
    """The non-causal (Wiener) bound on z2: the integral of S_zz - S_zy S_yy^-1 S_yz over frequency.

    No causal controller does better; the causal infimum :func:`full_order_h2` lies between this and
    any design's cost.  On a log grid (default 1e-6 to 1e5 Hz, 200 points a decade), trapezoid rule.
    """
    f = np.logspace(-6, 5, 2201) if f_hz is None else np.asarray(f_hz, dtype=float)
    Pf = gp.freqresp(f)  # block by block: no digits lost to P's range
    a, M = Pf[1, :N_W], Pf[2:, :N_W]
    dens = np.empty(f.size)
    for i in range(f.size):
        s_zy = a[:, i] @ M[:, :, i].conj().T
        dens[i] = np.real(a[:, i] @ a[:, i].conj() - s_zy @ np.linalg.solve(M[:, :, i] @ M[:, :, i].conj().T,
                                                                               s_zy.conj()))
    return float(np.sqrt(2.0 * np.trapezoid(np.maximum(dens, 0.0), f)))


def h2syn_baseline(gp: GeneralizedPlant, rho: float = 1e-6) -> dict:
    """python-control's ``h2syn`` (SLICOT SB10HD) on the same problem, as a peer would run it.

    The four inputs u1..u4 and a penalty ``rho u`` on all of them (SB10HD needs D12 of full column
    rank); the controller is re-scored on z2 without the penalty.
    """
    import control

    from .objective import h2_squared

    P = gp.ss
    n_u = 4
    C = np.vstack([P.C[1:2], np.zeros((n_u, P.nstates)), P.C[2:]])
    D = np.vstack([P.D[1:2], np.hstack([np.zeros((n_u, N_W)), rho * np.eye(n_u)]), P.D[2:]])
    K = control.h2syn(control.ss(P.A, P.B, C, D), 4, n_u)
    P_z2 = StateSpace(P.A, P.B, P.C[1:], P.D[1:])
    cl = StateSpace(*lft_matrices(P_z2, *(np.asarray(m) for m in (K.A, K.B, K.C, K.D)), n_u)).prescaled()
    stable = bool(np.max(cl.poles().real) < 0)
    h2_sq, method = h2_squared(cl, output=0) if stable else (float("inf"), "unstable")
    return {"h2_cost": float(np.sqrt(h2_sq)), "controller_states": int(K.nstates), "rho": rho, "stable": stable,
            "method": method}
