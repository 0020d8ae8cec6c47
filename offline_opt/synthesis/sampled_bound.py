"""The full-order H2 bound of the sampled loop: the problem as the node runs it, solved by two DAREs.

The continuous-time bounds (:mod:`riccati`) let a controller act with unbounded bandwidth, so they say
nothing of how close a design is to the best loop a node at fs can run.  This one poses the same H2
problem on z2 (the same generalized plant, weights and band) as the graph runs it:

* the platform and every filter of P sampled exactly with a zero-order hold at fs;
* the noise inputs held over each sample (discrete white noise of variance fs, whose spectrum below
  the Nyquist frequency is P's unit intensity times sinc^2: within 3 % up to 100 Hz at 1024 Hz, where
  the in-band cost is rolled off);
* the command computed from the samples up to k applied from sample k + 1 on (one sample of compute
  delay, then the hold), from all four measurements y1..y4 (so any blend and any loop filter of any
  order), the blending inputs u1, u3 being sums inside the controller;
* z2 sampled at fs (its variance, which for a cost rolled off far below fs/2 is the continuous one).

Over controllers that see y up to k - 1 when they set the actuation of sample k, the optimum is the
one-step predictor (Kalman, with the cross-covariance of the held noise that enters both the state and
the measurement) and the LQ state feedback on the prediction (separation; e.g. Anderson and Moore,
*Optimal Filtering*, 1979, ch. 5, and *Optimal Control*, 1990, ch. 8).  Its cost with a control penalty
rho^2 |u|^2 is

    J(rho)^2 = tr(C1 Y C1') + tr(X L Psi L'),   Psi = V + C2 Y C2',

with Y the filter DARE's and X the control DARE's stabilising solutions, L the predictor gain.  J(rho)
is the cost of a realised controller, so it bounds the infimum from above, and goes down to it as rho
goes to zero; ``tr(C1 Y C1')`` (the one-step prediction error of z2, which no strictly causal
controller removes) bounds it from below.  Both are reported.

Both DAREs are solved by the structure-preserving doubling algorithm (Chu, Fan, Lin and Wang 2004,
"Structure-preserving algorithms for periodic discrete-time algebraic Riccati equations", Int. J.
Control 77) in 256-bit arithmetic (python-flint), as the continuous bounds are: the sampled P has
poles within 6e-7 of z = 1 and noise gains 13 decades apart, and in double precision SciPy's
``solve_discrete_are`` fails on it.  Each solution's residual is computed in the same precision and
checked.

Examples
--------
>>> import numpy as np
>>> X, res = dare_multiprecision(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
>>> round(float(X[0, 0]), 10), res < 1e-40   # x^2 - x/4 - 1 = 0: x = (1/4 + sqrt(1/16 + 4)) / 2
(1.1327822185, True)
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from offline_opt.statespace import structurally_reached

from .riccati import N_W, PREC_BITS, U_THETA, U_X, _arb, _eye, _precision, _to_numpy


def _solve(M, rhs):
    return M.mid().solve(rhs.mid(), algorithm="approx").mid()


def dare_multiprecision(A, B, Q, R, prec_bits: int = PREC_BITS, max_steps: int = 80):
    """Stabilising X of X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q, and its relative residual (SDA, ``prec_bits``).

    Doubling: A_{k+1} = A_k W^-1 A_k, G_{k+1} = G_k + A_k W^-1 G_k A_k', H_{k+1} = H_k + A_k' H_k W^-1 A_k,
    W = I + G_k H_k, from A_0 = A, G_0 = B R^-1 B', H_0 = Q; H_k converges to X quadratically in the closed
    loop's spectral radius (|z|^(2^k)).
    """
    with _precision(prec_bits) as flint:
        Aa, Ba, Qa, Ra = (_arb(m) for m in (A, B, Q, R))
        n = Aa.nrows()
        I = _eye(n)
        G = (Ba * _solve(Ra, Ba.transpose())).mid()
        H, Ak = Qa, Aa
        tol = 2.0 ** (-prec_bits / 2)
        for _ in range(max_steps):
            W = (I + G * H).mid()
            WiA = _solve(W, Ak)  # W^-1 A_k
            WiG = _solve(W, G)
            H_next = (H + Ak.transpose() * H * WiA).mid()
            G = (G + Ak * WiG * Ak.transpose()).mid()
            Ak = (Ak * WiA).mid()
            change = np.abs(_to_numpy(H_next - H)).max() / max(np.abs(_to_numpy(H_next)).max(), 1e-300)
            H = ((H_next + H_next.transpose()) * flint.arb(0.5)).mid()
            if change < tol:
                break
        else:
            raise np.linalg.LinAlgError(f"the doubling did not converge in {max_steps} steps")
        X = H
        BtX = Ba.transpose() * X
        gain = _solve((Ra + BtX * Ba).mid(), (BtX * Aa).mid())  # (R + B'XB)^-1 B'XA
        AtXA = Aa.transpose() * X * Aa
        res = _to_numpy((AtXA - (BtX * Aa).transpose() * gain + Qa - X).mid())
        scale = max(np.abs(_to_numpy(m)).max() for m in (AtXA, Qa, X))
        return _to_numpy(X), float(np.abs(res).max() / scale)


def sampled_plant(gp, fs: float):
    """(A, B1, B2, C1, C2, D21) of P sampled at fs, reduced to the states the noise or the actuators reach and
    z2 or y see: ZOH on u2, u4 and on the noise (held, variance fs: B1 and D21 scaled by sqrt(fs))."""
    P = gp.ss
    cols_u = [U_THETA, U_X]
    keep = structurally_reached(P.A, P.B[:, list(range(N_W)) + cols_u]) & structurally_reached(P.A.T, P.C[1:].T)
    A = P.A[np.ix_(keep, keep)]
    Bw, Bu = P.B[keep, :N_W], P.B[np.ix_(keep, cols_u)]
    C1, C2 = P.C[1:2, keep], P.C[2:, keep]
    if np.any(P.D[1, :N_W] != 0) or np.any(P.D[2:, cols_u] != 0) or np.any(P.D[1, cols_u] != 0):
        raise ValueError("the sampled bound needs z2 free of direct feedthrough and y free of u2, u4's")
    n, T = A.shape[0], 1.0 / fs
    aug = np.zeros((2 * n, 2 * n))
    aug[:n, :n] = A * T
    aug[:n, n:] = np.eye(n) * T
    E = scipy.linalg.expm(aug)
    Ad, Gamma = E[:n, :n], E[:n, n:]  # Gamma = int_0^T e^{A s} ds
    root = np.sqrt(fs)
    return Ad, Gamma @ Bw * root, Gamma @ Bu, C1, C2, P.D[2:, :N_W] * root


def sampled_h2_bound(gp, fs: float, prec_bits: int = PREC_BITS, rho_sq=(1e-6, 1e-9, 1e-12)) -> dict:
    """The full-order H2 bound on z2 of the loop sampled at ``fs`` (module docstring), in P's units.

    ``gp``: the physical generalized plant (no Pade delay: the sampled problem holds the real one).
    ``rho_sq``: control penalties, relative to the largest of B2' C1' C1 B2, tried in turn until J lies within
    0.5 % of the floor (below 1e-12 the doubling loses its digits at 256 bits: tried, it diverged).  Returns
    ``h2_cost`` (J at the last penalty, a realised controller's cost), ``floor`` (the one-step prediction
    error, a lower bound: the infimum lies between them), the penalties' costs, the states and the residuals.
    """
    out = discrete_h2_bound(*sampled_plant(gp, fs), prec_bits=prec_bits, rho_sq=rho_sq)
    return out | {"fs_hz": float(fs)}


def discrete_h2_bound(A, B1, B2, C1, C2, D21, prec_bits: int = PREC_BITS, rho_sq=(1e-6, 1e-9, 1e-12),
                      with_controller: bool = False) -> dict:
    """The H2 bound of x+ = A x + B1 w + B2 u, z = C1 x, y = C2 x + D21 w over controllers whose u[k] sees
    y up to k - 1 (w unit white): :func:`sampled_h2_bound` on a sampled plant's matrices.  ``with_controller``:
    also the realised controller of the last penalty, ``(L, F, R)``: x_hat+ = A x_hat + B2 u + L (y - C2 x_hat),
    u = -F x_hat, its cost including u' R u."""
    V = D21 @ D21.T
    if np.linalg.matrix_rank(V) < V.shape[0]:
        raise ValueError("D21 D21' is singular: a measurement without noise of its own")
    S = B1 @ D21.T
    Vi = np.linalg.inv(V)
    # the filter DARE, the cross term taken out: A_bar = A - S V^-1 C2, W_bar = B1 (I - D21' V^-1 D21) B1'
    A_bar = A - S @ Vi @ C2
    Bj = B1 - S @ Vi @ D21
    Y, res_y = dare_multiprecision(A_bar.T, C2.T, Bj @ Bj.T, V, prec_bits)
    Psi = V + C2 @ Y @ C2.T
    L = (A @ Y @ C2.T + S) @ np.linalg.inv(Psi)
    floor_sq = float(np.trace(C1 @ Y @ C1.T))
    scale = float(np.max(np.abs(B2.T @ C1.T @ C1 @ B2))) or 1.0
    costs, res_x = [], None
    for r in rho_sq:
        X, res_x = dare_multiprecision(A, B2, C1.T @ C1, r * scale * np.eye(B2.shape[1]), prec_bits)
        J = float(np.sqrt(floor_sq + np.trace(X @ L @ Psi @ L.T)))
        costs.append(J)
        if J - np.sqrt(floor_sq) <= 5e-3 * J:
            break
    for name, res in (("filter", res_y), ("control", res_x)):
        if not res < 1e-20:
            raise np.linalg.LinAlgError(f"the {name} DARE's solution is not accurate (residual {res:.2g})")
    converged = costs[-1] - np.sqrt(floor_sq) <= 5e-3 * costs[-1]  # the infimum pinned within 0.5 %
    out = {"h2_cost": costs[-1], "floor": float(np.sqrt(floor_sq)), "costs_by_penalty": costs,
            "penalties": list(rho_sq[:len(costs)]), "converged": bool(converged), "states": int(A.shape[0]),
            "residual_filter": res_y, "residual_control": res_x}
    if with_controller:
        R = rho_sq[len(costs) - 1] * scale * np.eye(B2.shape[1])
        out["controller"] = (L, np.linalg.solve(R + B2.T @ X @ B2, B2.T @ X @ A), R)
    return out
