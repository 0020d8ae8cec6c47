"""Discrete-time check at the node rate: Tustin filters, ZOH plant, one sample of compute delay.

The design is continuous; the controller runs at fs with a one-sample
delay between reading the sensors and applying the command.  We rebuild the
closed loop in discrete time (plant discretised exactly with a zero-order
hold, filters by the bilinear transform, a z^-1 on the torque and force
commands; the blends are used within the sample)
and check that every pole lies inside the unit circle.  Margins are those
of each loop's own gain K p (the other loop open), continuous against
discrete.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal

from offline_opt.statespace import StateSpace


def _c2d(sys: StateSpace, fs: float, method: str):
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((sys.A, sys.B, sys.C, sys.D), 1.0 / fs, method=method)
    return Ad, Bd, Cd, Dd


def _c2d_delta(sys: StateSpace, fs: float, method: str):
    """(Ad - I, Bd, Cd, Dd), with Ad - I formed without subtracting I.

    Poles far below fs sit within ~1e-7 of z = 1; Ad - I computed as a
    difference keeps only a few digits of them, and the eigenvalues of the
    sampled loop then scatter across the unit circle.  So: ZOH
    Ad - I = A Gamma, Gamma = int_0^T e^{As} ds (one expm of an augmented
    matrix), Bd = Gamma B; Tustin Ad - I = (I - A T/2)^-1 A T.
    """
    T = 1.0 / fs
    n, m = sys.B.shape
    if method == "zoh":
        aug = np.zeros((2 * n, 2 * n))
        aug[:n, :n] = sys.A * T
        aug[:n, n:] = np.eye(n) * T
        gamma = scipy.linalg.expm(aug)[:n, n:]
        return sys.A @ gamma, gamma @ sys.B, sys.C, sys.D
    Ad, Bd, Cd, Dd = _c2d(sys, fs, "bilinear")
    delta = np.linalg.solve(np.eye(n) - sys.A * T / 2, sys.A * T)
    return delta, Bd, Cd, Dd


def discrete_closed_loop_poles(P: StateSpace, filters: list[StateSpace], fs: float, n_u: int = 4,
                               delayed=(1, 3)) -> np.ndarray:
    """Poles of the sampled closed loop with a one-sample delay on the actuator commands.

    Only the actuator commands (u2 = torque, u4 = force: ``delayed``) wait a
    sample; the blends u1 = H_theta(y1) and u3 = H_x(y3) are computed and used
    within the same sample, as the controller does.
    """
    from offline_opt.statespace import block_diag

    Ap, Bp, Cp, Dp = _c2d_delta(P, fs, "zoh")
    K = block_diag(*filters)
    Ak, Bk, Ck, Dk = _c2d_delta(K, fs, "bilinear")
    nz = P.shape[0] - n_u
    nw = P.shape[1] - n_u
    B2 = Bp[:, nw:]
    C2, D22 = Cp[nz:], Dp[nz:, nw:]
    n, nk, nd = Ap.shape[0], Ak.shape[0], len(delayed)
    S = np.zeros((n_u, nd))  # u = S d + R (filter output), d the delayed commands
    S[list(delayed), range(nd)] = 1.0
    R = np.eye(n_u)
    R[list(delayed), list(delayed)] = 0.0
    # y = C2 x + D22 u;  v = Ck xk + Dk y (filter outputs);  u = S d + R v;  d+ = S^T v
    # => y = M (C2 x + D22 S d + D22 R Ck xk), M = (I - D22 R Dk)^-1
    M = np.linalg.inv(np.eye(C2.shape[0]) - D22 @ R @ Dk)
    Yx, Yk, Yd = M @ C2, M @ D22 @ R @ Ck, M @ D22 @ S
    Vx, Vk, Vd = Dk @ Yx, Ck + Dk @ Yk, Dk @ Yd
    Ux, Uk, Ud = R @ Vx, R @ Vk, S + R @ Vd
    # A holds (closed-loop matrix - I); the poles are 1 + its eigenvalues.
    A = np.zeros((n + nk + nd, n + nk + nd))
    A[:n, :n] = Ap + B2 @ Ux
    A[:n, n:n + nk] = B2 @ Uk
    A[:n, n + nk:] = B2 @ Ud
    A[n:n + nk, :n] = Bk @ Yx
    A[n:n + nk, n:n + nk] = Ak + Bk @ Yk
    A[n:n + nk, n + nk:] = Bk @ Yd
    A[n + nk:, :n] = S.T @ Vx
    A[n + nk:, n:n + nk] = S.T @ Vk
    A[n + nk:, n + nk:] = S.T @ Vd - np.eye(nd)
    balanced, _ = scipy.linalg.matrix_balance(A, permute=False)
    return 1.0 + np.linalg.eigvals(balanced)


def sampled_loop_poles(p: StateSpace, K: StateSpace, fs: float, delay: bool = True) -> np.ndarray:
    """Poles of one sampled feedback loop: plant p (ZOH), filter K (Tustin), command = -K y a sample late.

    The generalized plant is a cascade: y1 and y3 carry no platform motion (only
    noise and, for y3, the tilt coupling T theta), so H_theta, H_x and T sit
    outside every loop and the closed loop's poles are those of the two loops
    K_theta p_theta and K_x p_x, of H_theta and H_x, and of T and the fixed
    noise and weight filters.  Each loop is a small matrix whose eigenvalues
    are accurate; the whole 100-state sampled loop's are not (its slow poles
    crowd within 1e-7 of z = 1).
    """
    Ap, Bp, Cp, Dp = _c2d(p, fs, "zoh")
    Ak, Bk, Ck, Dk = _c2d(K, fs, "bilinear")
    n, nk = Ap.shape[0], Ak.shape[0]
    if not delay:  # u = -(Ck xk + Dk y), y = Cp xp (p strictly proper)
        A = np.block([[Ap - Bp @ Dk @ Cp, -Bp @ Ck], [Bk @ Cp, Ak]])
        return np.linalg.eigvals(A)
    A = np.zeros((n + nk + 1, n + nk + 1))
    A[:n, :n] = Ap
    A[:n, n + nk:] = -Bp
    A[n:n + nk, :n] = Bk @ Cp
    A[n:n + nk, n:n + nk] = Ak
    A[n + nk:, :n] = Dk @ Cp
    A[n + nk:, n:n + nk] = Ck
    return np.linalg.eigvals(A)


def loop_margins(L: np.ndarray, f: np.ndarray) -> dict:
    """Unity-gain frequencies, phase margin (deg) and gain margin (dB) of a loop gain on a grid.

    With our positive interconnection the loop gain of negative feedback is K p
    (the minus sign is in P), so the critical point is -1.  With several
    crossings, the phase margin is the one of the crossing nearest -180 deg,
    signed (MATLAB ``margin``'s convention): a crossing at +69 deg is 111 deg
    from the critical point, not a margin of -111.

    Examples
    --------
    >>> f = np.logspace(-1, 2, 3001)
    >>> L = 10.0 / (1j * f) * np.exp(-1j * np.pi / 3)  # crosses 1 at 10 Hz with phase -150 deg
    >>> round(loop_margins(L, f)["phase_margin_deg"], 3)
    30.0
    """
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L))
    ugf = []
    pm = np.inf
    for i in np.nonzero(np.diff(np.sign(mag - 1.0)))[0]:
        t = (0 - np.log(mag[i])) / (np.log(mag[i + 1]) - np.log(mag[i]))
        fu = float(np.exp(np.log(f[i]) + t * (np.log(f[i + 1]) - np.log(f[i]))))
        phase = ph[i] + t * (ph[i + 1] - ph[i])
        ugf.append(fu)
        crossing = float(np.degrees((phase % (2 * np.pi)) - np.pi))
        pm = crossing if abs(crossing) < abs(pm) else pm
    gm = np.inf
    wrapped = (ph + np.pi) % (2 * np.pi) - np.pi  # phase relative to -180 deg crossing at 0
    for i in np.nonzero(np.diff(np.sign(wrapped)))[0]:
        if abs(wrapped[i] - wrapped[i + 1]) < np.pi:  # a real crossing, not a wrap
            gm = min(gm, float(-20 * np.log10(mag[i])) if mag[i] < 1 else gm)
    return {"ugf_hz": ugf, "phase_margin_deg": pm, "gain_margin_db": gm}


def discrete_check(gp, filters_scaled: list[StateSpace], fs: float, margins: bool = True) -> dict:
    """Stability of the sampled loop and (``margins``) each loop's margins, continuous against discrete.

    ``gp`` must be the physical plant (no design delay): the sampled loop has
    its own, one sample of compute plus the hold.
    """
    radii = {}
    for loop, k_index, p_name in (("theta", 1, "p_theta"), ("x", 3, "p_x")):
        radii[f"{loop}_loop"] = float(np.max(np.abs(sampled_loop_poles(gp.blocks[p_name], filters_scaled[k_index], fs))))
    for name, k_index in (("H_theta", 0), ("H_x", 2)):
        Ad = _c2d(filters_scaled[k_index], fs, "bilinear")[0]
        radii[name] = float(np.max(np.abs(np.linalg.eigvals(Ad)))) if Ad.size else 0.0
    rho = max(radii.values())
    out = {"fs_hz": fs, "delay_samples": 1, "spectral_radius": rho, "spectral_radius_by_part": radii,
           "stable": bool(rho < 1.0)}
    if not margins:
        return out
    f = np.logspace(-3, np.log10(fs / 2) - 1e-3, 3000)
    zinv = np.exp(-2j * np.pi * f / fs)
    for loop, k_index, p_name in (("theta", 1, "p_theta"), ("x", 3, "p_x")):
        K = filters_scaled[k_index]
        p = gp.blocks[p_name].freqresp(f)[0, 0]
        Lc = K.freqresp(f)[0, 0] * p
        Kd = scipy.signal.cont2discrete((K.A, K.B, K.C, K.D), 1.0 / fs, method="bilinear")
        Kz = StateSpace(*Kd[:4])
        # Discrete filter response at z = e^{j w T}: evaluate (z I - A)^-1 directly.
        Kdz = np.array([(Kz.C @ np.linalg.solve(np.exp(2j * np.pi * fi / fs) * np.eye(Kz.nstates) - Kz.A, Kz.B)
                         + Kz.D)[0, 0] for fi in f])
        zoh = np.sinc(f / fs) * np.exp(-1j * np.pi * f / fs)  # hold: (1 - e^{-sT})/(sT)
        Ld = Kdz * p * zoh * zinv
        mc, md = loop_margins(Lc, f), loop_margins(Ld, f)
        out[loop] = {"continuous": mc, "discrete": md,
                     "phase_margin_lost_deg": mc["phase_margin_deg"] - md["phase_margin_deg"]}
    return out
