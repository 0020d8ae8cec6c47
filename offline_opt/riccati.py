"""Peer baseline: the full-order (unstructured) H2-optimal controller, from two Riccati equations.

The unconstrained H2 problem on z2 alone, a full controller from the four
measurements to the two actuators (u2, u4; the blending inputs u1 and u3 only
add to measurements the controller already has): a lower bound for the
structured, fixed-order design, which must also meet the H-infinity bound on z1.

Why not ``control.h2syn`` (SLICOT SB10HD) alone: on this plant it fails ("X-Riccati
not solved"), and so does SciPy's ``solve_continuous_are`` ("eigenvalues too close
to the imaginary axis").  P holds modes that one Riccati equation cannot see:
copies of the ISI's lightly damped resonances (zeta = 0.005) driven only by the
ground (uncontrollable from u) or only by u (unseen by the noise), and the tilt
regularisation's poles at 1e-4 Hz, unobservable from z2.  Each gives the
Hamiltonian a pair +-lambda within rounding of the axis.  They are stable, so the
Riccati solution is known on them in closed form: zero on the unobservable
part, a Sylvester and a Lyapunov equation on the uncontrollable part.
:func:`care` splits them off (structurally: a permutation of the states) and
solves the Riccati equation on the rest only, as in Zhou, Doyle and
Glover, *Robust and Optimal Control* (1996), section 13.

D12 = 0 here (z2 holds no control effort): a penalty ``rho u`` is added (the
cheap-control regularisation) and the controller is re-scored on P without it;
:func:`riccati_h2` does so for a decreasing rho and keeps the best.

Examples
--------
>>> import numpy as np
>>> X = care(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.eye(1))
>>> round(float(X[0, 0]), 6)  # -2x - x^2 + 1 = 0
0.414214
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sl

from .genplant import GeneralizedPlant, lft_matrices
from .statespace import StateSpace

U_THETA, U_X = 7, 9  #: columns of u2 and u4 in P's inputs
N_W = 6


def _staircase(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, int]:
    """Permutation Z and k: Z' A Z = [[A_c, *], [0, A_u]], Z' B = [B_c; 0], the first k states reachable from B.

    Structural reachability on the zero pattern (state j drives state i if A[i, j] != 0): P is an
    interconnection of blocks, so its uncontrollable and unobservable parts are exact zeros, and a
    permutation finds them with no rank decision.  (An orthogonal staircase, SLICOT AB01ND, mixes
    entries from 1e-4 to 1e5 and misjudges the ranks here.)
    """
    n = A.shape[0]
    reached = np.any(B != 0, axis=1)
    frontier = reached.copy()
    drives = A != 0
    while frontier.any():
        new = np.any(drives[:, frontier], axis=1) & ~reached
        reached |= new
        frontier = new
    order = np.concatenate([np.flatnonzero(reached), np.flatnonzero(~reached)])
    return np.eye(n)[:, order], int(reached.sum())


def care(A: np.ndarray, B: np.ndarray, C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stabilising X of A'X + XA - X B R^-1 B' X + C'C = 0, with stable modes split off first.

    Needs every mode of A that (A, B) cannot control, or C cannot see, to be
    stable (here A is stable: the plant's open loop).
    """
    n = A.shape[0]
    # unobservable part: X = 0 there
    Zo, ko = _staircase(A.T, C.T)
    Ao, Bo, Co = Zo.T @ A @ Zo, Zo.T @ B, C @ Zo
    if ko < n and np.max(np.linalg.eigvals(Ao[ko:, ko:]).real, initial=-np.inf) >= 0:
        raise np.linalg.LinAlgError("an unobservable mode is not stable: no stabilising Riccati solution")
    A1, B1, C1 = Ao[:ko, :ko], Bo[:ko], Co[:, :ko]
    # uncontrollable (but observable) part: Sylvester and Lyapunov equations
    Zc, kc = _staircase(A1, B1)
    A2, B2, C2 = Zc.T @ A1 @ Zc, Zc.T @ B1, C1 @ Zc
    Acc, Acu, Auu = A2[:kc, :kc], A2[:kc, kc:], A2[kc:, kc:]
    Bc, Cc, Cu = B2[:kc], C2[:, :kc], C2[:, kc:]
    if kc < ko and np.max(np.linalg.eigvals(Auu).real) >= 0:
        raise np.linalg.LinAlgError("an uncontrollable mode is not stable: (A, B) is not stabilisable")
    Rinv = np.linalg.inv(R)
    X = np.zeros((ko, ko))
    if kc:
        Xc = _care_minimal(Acc, Bc, Cc, R)
        X[:kc, :kc] = Xc
        if kc < ko:
            Acl = Acc - Bc @ Rinv @ Bc.T @ Xc
            Xcu = sl.solve_sylvester(Acl.T, Auu, -(Xc @ Acu + Cc.T @ Cu))
            G = Xcu.T @ Bc @ Rinv @ Bc.T @ Xcu
            Q = Acu.T @ Xcu + Xcu.T @ Acu - G + Cu.T @ Cu
            Xuu = sl.solve_continuous_lyapunov(Auu.T, -(Q + Q.T) / 2)
            X[:kc, kc:], X[kc:, :kc], X[kc:, kc:] = Xcu, Xcu.T, Xuu
    elif ko:
        X = sl.solve_continuous_lyapunov(A1.T, -C1.T @ C1)
    Xo = Zc @ X @ Zc.T
    full = np.zeros((n, n))
    full[:ko, :ko] = Xo
    out = Zo @ full @ Zo.T
    return (out + out.T) / 2


def _lyapunov_refined(M: np.ndarray, Q: np.ndarray, steps: int = 2) -> np.ndarray:
    """X of M'X + XM + Q = 0, refined with its residual (Bartels-Stewart loses digits on P's spread)."""
    X = sl.solve_continuous_lyapunov(M.T, -Q)
    for _ in range(steps):
        X = X + sl.solve_continuous_lyapunov(M.T, -(M.T @ X + X @ M + Q))
    return (X + X.T) / 2


def _care_minimal(A, B, C, R, newton_steps: int = 30) -> np.ndarray:
    """The Riccati solution of a controllable and observable (A, B, C): Schur, then Newton.

    In diagonally scaled coordinates (P's states span many decades; where A is stable, the scaling
    also gives both Gramians the same diagonal, as in
    :func:`offline_opt.statespace.balanced_gramians`), SciPy's Schur solution is the start, or, if
    the Schur method fails and A is stable, the zero gain.  Newton-Kleinman steps (a Lyapunov
    equation each, refined) then take the residual down: a Schur solution alone left 9e-2 here.
    """
    from .statespace import balanced_gramians, equilibrating_scale

    stable = np.max(np.linalg.eigvals(A).real) < 0
    Rh = np.linalg.cholesky(R)
    d = balanced_gramians(A, B @ np.linalg.inv(Rh).T, C)[5] if stable else equilibrating_scale(A, B, C)
    As, Bs, Cs = A * d[None, :] / d[:, None], B / d[:, None], C * d[None, :]  # x = diag(d) x_s
    Q = Cs.T @ Cs
    try:
        X = sl.solve_continuous_are(As, Bs, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        if not stable:
            raise
        X = _lyapunov_refined(As, Q)  # Kleinman from F = 0
    best, best_res = X, care_residual(As, Bs, Cs, R, X)
    for _ in range(newton_steps):
        F = -np.linalg.solve(R, Bs.T @ X)
        Acl = As + Bs @ F
        if np.max(np.linalg.eigvals(Acl).real) >= 0:
            break
        X = _lyapunov_refined(Acl, Q + F.T @ R @ F)
        res = care_residual(As, Bs, Cs, R, X)
        if not res < best_res:
            break
        best, best_res = X, res
        if res < 1e-12:
            break
    return best / d[:, None] / d[None, :]


def care_residual(A, B, C, R, X) -> float:
    """||A'X + XA - X B R^-1 B' X + C'C|| relative to its largest term (rounding gives ~1e-16 x cond)."""
    AX, XGX, Q = A.T @ X, X @ B @ np.linalg.solve(R, B.T @ X), C.T @ C
    res = AX + AX.T - XGX + Q
    return float(np.linalg.norm(res) / max(np.linalg.norm(AX), np.linalg.norm(XGX), np.linalg.norm(Q)))


def h2_controller(A, B1, B2, C1, C2, D21, rho: float):
    """The full-order H2 controller (Ak, Bk, Ck) of x' = Ax + B1 w + B2 u, z = [C1 x; rho u], y = C2 x + D21 w.

    Positive interconnection u = K y.  Also returns the two Riccati residuals.
    """
    R_x = rho ** 2 * np.eye(B2.shape[1])
    X = care(A, B2, C1, R_x)
    F = -np.linalg.solve(R_x, B2.T @ X)
    # the filter Riccati: the dual problem, once the noise cross term is taken out
    R_y = D21 @ D21.T
    S = B1 @ D21.T
    Aj = A - S @ np.linalg.solve(R_y, C2)
    proj = np.eye(D21.shape[1]) - D21.T @ np.linalg.solve(R_y, D21)
    Bj = B1 @ proj
    Y = care(Aj.T, C2.T, Bj.T, R_y)
    L = -(Y @ C2.T + S) @ np.linalg.inv(R_y)
    Ak = A + B2 @ F + L @ C2
    return Ak, -L, F, (care_residual(A, B2, C1, R_x, X), care_residual(Aj.T, C2.T, Bj.T, R_y, Y))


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
    stable = bool(np.max(np.linalg.eigvals(cl.A).real) < 0)
    h2_sq, method = h2_squared(cl, output=0) if stable else (float("inf"), "unstable")
    return {"h2_cost": float(np.sqrt(h2_sq)), "controller_states": int(K.nstates), "rho": rho, "stable": stable,
            "method": method}


def riccati_h2(gp: GeneralizedPlant, rhos=(1e2, 1.0, 1e-2, 1e-4), zero_hz=(1e-5,)) -> dict:
    """Full-order H2 synthesis on z2 of ``gp``: the best cost, re-scored on ``gp`` itself, and how it was found.

    Two regularisations, each swept towards its limit: the control penalty ``rho`` (D12 = 0) and
    W_x's double zero moved from the origin to -2 pi ``zero_hz`` (u -> z2 has that zero on the
    imaginary axis, where the control Riccati equation has no stabilising solution).  Every
    controller is scored on the unregularised plant; the infimum is approached, not reached.
    """
    from .genplant import build_generalized_plant
    from .objective import h2_squared

    P = gp.ss
    P_z2 = StateSpace(P.A, P.B, P.C[1:], P.D[1:])
    tried = []
    for fz in zero_hz:
        Pe = build_generalized_plant(gp.config, fits=gp.fits, weight_origin_zero_hz=fz).ss
        A, B, C, D = Pe.A, Pe.B, Pe.C, Pe.D
        B1, B2 = B[:, :N_W], B[:, [U_THETA, U_X]]
        C1, C2, D21 = C[1:2], C[2:], D[2:, :N_W]
        if np.any(D[1:2, :N_W]) or np.any(D[2:, [U_THETA, U_X]]):
            raise ValueError("riccati_h2 expects D11 = 0 on z2 and D22 = 0 from u2, u4")
        for rho in rhos:
            entry = {"rho": rho, "zero_hz": fz}
            try:
                Ak, Bk, F, residuals = h2_controller(A, B1, B2, C1, C2, D21, rho)
            except (np.linalg.LinAlgError, ValueError) as exc:
                tried.append(entry | {"error": str(exc).strip()})
                continue
            Ck = np.zeros((4, A.shape[0]))
            Ck[[1, 3]] = F  # u2 and u4; u1 = u3 = 0
            cl = StateSpace(*lft_matrices(P_z2, Ak, Bk, Ck, np.zeros((4, 4)), 4)).prescaled()
            stable = bool(np.max(np.linalg.eigvals(cl.A).real) < 0)
            h2_sq, method = h2_squared(cl, output=0) if stable else (float("inf"), "unstable")
            tried.append(entry | {"h2_cost": float(np.sqrt(h2_sq)), "stable": stable, "method": method,
                                  "residual_x": residuals[0], "residual_y": residuals[1]})
    # Any stabilising controller bounds the optimum from above, K = 0 among them (P is stable):
    # a "solution" costing more than the open loop is rounding, not an optimum.
    open_loop = float(np.sqrt(h2_squared(P_z2.select([0], list(range(N_W))).prescaled(), output=0)[0]))
    for t in tried:
        if t.get("stable") and not t["h2_cost"] < open_loop:
            t.update(stable=False, error=f"cost {t['h2_cost']:.4g} above the open loop's {open_loop:.4g}: not an optimum")
    good = [t for t in tried if t.get("stable")]
    if not good:
        raise np.linalg.LinAlgError("no stabilising full-order H2 controller: " + "; ".join(
            f"rho {t['rho']:g}, zero {t['zero_hz']:g} Hz: {t.get('error', 'unstable')}" for t in tried)
            + f" (open loop {open_loop:.4g})")
    best = min(good, key=lambda t: t["h2_cost"])
    return {"h2_cost": best["h2_cost"], "open_loop_cost": open_loop, "controller_states": int(P.nstates), "rho": best["rho"],
            "zero_hz": best["zero_hz"], "stable": True, "method": best["method"], "per_rho": tried}
