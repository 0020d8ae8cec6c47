"""A small continuous-time state-space type and the operations the project needs.

Kept deliberately plain (numpy arrays A, B, C, D) so that the generalized plant,
the optimiser and the ROS nodes share one representation.  Frequencies at the
interface are in Hz; the Laplace variable inside is in rad/s.

Examples
--------
>>> import numpy as np
>>> lp = zpk_to_ss([], [-2 * np.pi], 2 * np.pi)      # first-order low-pass at 1 Hz
>>> round(float(abs(lp.freqresp([1.0])[0, 0, 0])), 12)   # -3 dB at the corner
0.707106781187
"""
from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg


@dataclasses.dataclass(frozen=True)
class StateSpace:
    """x' = A x + B u, y = C x + D u (continuous time, s in rad/s)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        A = np.atleast_2d(np.asarray(self.A, dtype=float)) if np.size(self.A) else np.zeros((0, 0))
        D = np.atleast_2d(np.asarray(self.D, dtype=float))
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float).reshape(n, D.shape[1])
        C = np.asarray(self.C, dtype=float).reshape(D.shape[0], n)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    @property
    def nstates(self) -> int:
        return self.A.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        return self.D.shape

    def poles(self) -> np.ndarray:
        """Eigenvalues of A, block by block over the strongly connected parts of its graph.

        An interconnection of blocks (the generalized plant, a loop closed on part of it) is
        block triangular up to a permutation; its eigenvalues are those of the diagonal blocks.
        Taken whole, a slow lightly damped block beside entries of 3e4 comes out with
        perturbations of 1e-3 rad/s (a stable pole at -9e-4 read as +2e-3); taken block by
        block each keeps its own accuracy.
        """
        return structured_eigvals(self.A)

    def is_stable(self, margin: float = 0.0) -> bool:
        """True if every pole has real part below ``-margin`` (rad/s)."""
        return bool(np.all(self.poles().real < -margin))

    def freqresp(self, f_hz) -> np.ndarray:
        """Complex response, shape (outputs, inputs, len(f_hz))."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        ny, nu = self.shape
        out = np.empty((ny, nu, f.size), dtype=complex)
        if self.nstates == 0:
            out[:] = self.D[:, :, None]
            return out
        # A plain LU solve per frequency.  (A Hessenberg reduction would be faster,
        # but its orthogonal mixing of states smears rounding errors of the
        # large-gain blocks (T: 2.5e7 at DC) into structurally zero entries.)
        # Stacked solves, a block of frequencies at a time: numpy's solve runs LAPACK's gesv on each matrix of a
        # stack as it does on one (16384 frequencies of a 20-state system: 0.64 s one by one, the Python calls).
        eye = np.eye(self.nstates)
        if f.size <= 8:  # a few points (a margin's search asks for one at a time): the stack's set-up costs more
            for i, fi in enumerate(f):
                out[:, :, i] = self.C @ np.linalg.solve(2j * np.pi * fi * eye - self.A, self.B) + self.D
            return out
        block = max(1, 2**21 // (self.nstates * self.nstates))  # 32 MiB of complex matrices at most
        for lo in range(0, f.size, block):
            s = 2j * np.pi * f[lo:lo + block]
            x = np.linalg.solve(s[:, None, None] * eye - self.A, np.broadcast_to(self.B, (s.size, *self.B.shape)))
            out[:, :, lo:lo + block] = np.moveaxis(self.C @ x + self.D, 0, -1)
        return out

    def select(self, outputs=None, inputs=None) -> "StateSpace":
        """Sub-system with the given output and input indices."""
        o = slice(None) if outputs is None else list(outputs)
        i = slice(None) if inputs is None else list(inputs)
        return StateSpace(self.A, self.B[:, i], self.C[o, :], self.D[o][:, i])

    def series(self, other: "StateSpace") -> "StateSpace":
        """``other`` after ``self``: y = other(self(u))."""
        n1, n2 = self.nstates, other.nstates
        A = np.block([[self.A, np.zeros((n1, n2))], [other.B @ self.C, other.A]])
        B = np.vstack([self.B, other.B @ self.D])
        C = np.hstack([other.D @ self.C, other.C])
        return StateSpace(A, B, C, other.D @ self.D)

    def scaled(self, out_scale=1.0, in_scale=1.0) -> "StateSpace":
        """diag(out_scale) G diag(in_scale)."""
        so = np.broadcast_to(np.asarray(out_scale, float), (self.shape[0],))
        si = np.broadcast_to(np.asarray(in_scale, float), (self.shape[1],))
        return StateSpace(self.A, self.B * si, so[:, None] * self.C, so[:, None] * self.D * si)

    def similarity(self, T: np.ndarray) -> "StateSpace":
        """Coordinates x = T z."""
        Ti = np.linalg.inv(T)
        return StateSpace(Ti @ self.A @ T, Ti @ self.B, self.C @ T, self.D)

    def prescaled(self) -> "StateSpace":
        """Diagonal (power-of-two) equilibration of [[A, B], [C, 0]], as MATLAB's ssbal/prescale.

        Exact: it changes the coordinates, never the transfer function.
        """
        if self.nstates == 0:
            return self
        return self.similarity(np.diag(equilibrating_scale(self.A, self.B, self.C)))

    def gramians(self) -> tuple[np.ndarray, np.ndarray]:
        """Controllability and observability Gramians (stable systems only)."""
        if not self.is_stable():
            raise ValueError("Gramians need a stable system")
        Wc = scipy.linalg.solve_continuous_lyapunov(self.A, -self.B @ self.B.T)
        Wo = scipy.linalg.solve_continuous_lyapunov(self.A.T, -self.C.T @ self.C)
        return Wc, Wo

    def hankel_singular_values(self) -> np.ndarray:
        Wc, Wo = self.gramians()
        ev = np.linalg.eigvals(Wc @ Wo)
        return np.sort(np.sqrt(np.abs(ev.real)))[::-1]

    def h2_norm(self) -> float:
        """H2 norm (Lyapunov); infinite if D is not zero or the system unstable."""
        if not self.is_stable():
            return float("inf")
        if np.any(self.D != 0):
            return float("inf")
        Wc = scipy.linalg.solve_continuous_lyapunov(self.A, -self.B @ self.B.T)
        trace = float(np.trace(self.C @ Wc @ self.C.T))
        if not trace >= 0:  # Bartels-Stewart lost every digit (P's spread): never a silent zero
            raise FloatingPointError(f"the Lyapunov solution gives a negative trace ({trace:.3g}); "
                                     "use offline_opt.synthesis.objective.h2_squared, which checks itself")
        return float(np.sqrt(trace))


def structurally_reached(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """States structurally reachable from B through A's zero pattern (state j drives i if A[i, j] != 0).

    An interconnection of blocks has exact zeros where no block drives another: a graph search finds what
    the inputs cannot reach, or an output cannot see, with no rank decision.
    """
    reached = np.any(B != 0, axis=1)
    frontier = reached.copy()
    drives = A != 0
    while frontier.any():
        new = np.any(drives[:, frontier], axis=1) & ~reached
        reached |= new
        frontier = new
    return reached


def structural_subsystem(sys: StateSpace, outputs) -> StateSpace:
    """The part of ``sys`` its inputs reach and the ``outputs`` rows see (zero pattern; same transfer function).

    A norm of one output of a large interconnection then sees none of the modes that cannot reach it: a
    lightly damped colouring pole of another loop is no spurious peak, and no source of round-off.
    """
    rows = list(outputs)
    keep = structurally_reached(sys.A, sys.B) & structurally_reached(sys.A.T, sys.C[rows].T)
    return StateSpace(sys.A[np.ix_(keep, keep)], sys.B[keep], sys.C[rows][:, keep], sys.D[rows])


def block_diag(*systems: StateSpace) -> StateSpace:
    """Systems side by side: inputs and outputs concatenated."""
    return StateSpace(
        scipy.linalg.block_diag(*[s.A for s in systems]) if any(s.nstates for s in systems) else np.zeros((0, 0)),
        scipy.linalg.block_diag(*[s.B for s in systems]),
        scipy.linalg.block_diag(*[s.C for s in systems]),
        scipy.linalg.block_diag(*[s.D for s in systems]),
    )


def _pair_roots(roots) -> tuple[list[float], list[complex]]:
    """Split roots into real ones and one representative (Im > 0) of each conjugate pair."""
    roots = np.asarray(roots, dtype=complex)
    real = [float(r.real) for r in roots if abs(r.imag) <= 1e-9 * max(1.0, abs(r))]
    cplx = [complex(r) for r in roots if r.imag > 1e-9 * max(1.0, abs(r))]
    n_neg = sum(1 for r in roots if r.imag < -1e-9 * max(1.0, abs(r)))
    if n_neg != len(cplx):
        raise ValueError("complex roots must come in conjugate pairs")
    return real, cplx


def _section(zeros: list[complex], poles: list[complex]) -> StateSpace:
    """Monic first- or second-order section prod(s - z) / prod(s - p), scaled by pole frequency."""
    num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
    den = np.real(np.poly(poles))
    order = len(poles)
    num = np.concatenate([np.zeros(order + 1 - num.size), num])
    if order == 1:
        a0 = den[1]
        w = max(abs(a0), 1e-300)
        d = num[0]
        # x' = -a0 x + w u ; y = (num1 - d a0)/w x + d u
        return StateSpace([[-a0]], [[w]], [[(num[1] - d * a0) / w]], [[d]])
    a1, a0 = den[1], den[2]
    w = np.sqrt(abs(a0)) if a0 != 0 else max(abs(a1), 1.0)
    d = num[0]
    r1, r0 = num[1] - d * a1, num[2] - d * a0
    # Scaled companion form with states (x, x'/w): both of order one for a unit input.
    A = np.array([[0.0, w], [-a0 / w, -a1]])
    B = np.array([[0.0], [w]])
    C = np.array([[r0 / w**2, r1 / w]])
    return StateSpace(A, B, C, [[d]])


def _group_freq(group) -> float:
    return float(np.sqrt(abs(np.prod(group))) ** (2 / len(group)))


def _second_order_groups(cplx: list[complex], real: list[float]) -> list[list[complex]]:
    """Complex pairs, then real roots paired by frequency; at most one first-order group."""
    groups = [[complex(c), complex(np.conj(c))] for c in cplx]
    rs = sorted(real, key=abs)
    groups += [[complex(a), complex(b)] for a, b in zip(rs[0::2], rs[1::2])]
    if len(rs) % 2:
        groups.append([complex(rs[-1])])
    return groups


def zpk_to_ss(zeros, poles, gain: float) -> StateSpace:
    """Well-scaled cascade realisation of a real, proper SISO zpk (rad/s).

    Zeros are paired with the poles nearest in frequency, each section is
    realised in a frequency-scaled companion form, and the gain is spread
    over the sections so that no state is orders of magnitude off the others.
    """
    zr, zc = _pair_roots(zeros)
    pr, pc = _pair_roots(poles)
    nz, npl = len(zr) + 2 * len(zc), len(pr) + 2 * len(pc)
    if nz > npl:
        raise ValueError(f"improper transfer function: {nz} zeros > {npl} poles")
    if npl == 0:
        return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[gain]])
    pole_groups = _second_order_groups(pc, pr)
    zero_groups = _second_order_groups(zc, zr)
    assigned: list[list[complex]] = [[] for _ in pole_groups]
    # Zeros from the lowest frequency up, each to the free pole group nearest in
    # frequency (zeros at the origin thus sit with the slowest poles, which keeps
    # every section's response moderate where the filter is small).
    def zfreq(zg):
        return max(_group_freq(zg), 1e-9)

    def place(groups) -> bool:
        for zg in groups:
            options = [i for i, pg in enumerate(pole_groups) if len(assigned[i]) + len(zg) <= len(pg)]
            if not options:
                return False
            pairs_first = [i for i in options if len(pole_groups[i]) >= len(zg) and not assigned[i]] or options
            i = min(pairs_first, key=lambda i: abs(np.log(zfreq(zg) / max(_group_freq(pole_groups[i]), 1e-300))))
            assigned[i].extend(zg)
        return True

    if not place(sorted(zero_groups, key=zfreq)):
        # The greedy order filled the pole pairs with real zeros and left a complex pair nowhere (an unsmoothed
        # site spectrum's fit did).  Complex pairs first, then the real zeros one by one, always fits: there are
        # no more zero pairs than pole pairs, and no more zeros than poles.  Only then, so that every other
        # realisation keeps its bits.
        assigned = [[] for _ in pole_groups]
        pairs = sorted((zg for zg in zero_groups if len(zg) == 2 and abs(zg[0].imag) > 0), key=zfreq)
        singles = sorted(([z] for zg in zero_groups if not (len(zg) == 2 and abs(zg[0].imag) > 0) for z in zg),
                         key=zfreq)
        if not place(pairs + singles):
            raise ValueError("could not place zeros into sections")
    sections = list(zip(assigned, pole_groups))
    # Each section normalised to unit gain at its pole frequency; total gain spread evenly.
    systems, norms = [], []
    for zs, pg in sections:
        sec = _section([complex(z) for z in zs], [complex(p) for p in pg])
        w = max(_group_freq(pg), 1e-12)
        mag = abs(sec.freqresp([w / (2 * np.pi)])[0, 0, 0])
        mag = mag if mag > 0 and np.isfinite(mag) else 1.0
        norms.append(mag)
        systems.append(sec.scaled(out_scale=1.0 / mag))
    total = gain * float(np.prod(norms))
    per = abs(total) ** (1.0 / len(systems))
    sign = np.sign(total) if total != 0 else 0.0
    out = systems[0].scaled(out_scale=per * sign)
    for sec in systems[1:]:
        out = out.series(sec.scaled(out_scale=per))
    # Equilibrate the states: a filter spanning many decades of gain otherwise
    # has states of wildly different sizes.
    return out.prescaled()


def ss_to_zpk(sys: StateSpace) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and high-frequency-normalised gain of a SISO system."""
    if sys.shape != (1, 1):
        raise ValueError("ss_to_zpk needs a SISO system")
    poles = sys.poles()
    n = sys.nstates
    # Transmission zeros from the Rosenbrock pencil.
    M = np.block([[sys.A, sys.B], [sys.C, sys.D]])
    N = scipy.linalg.block_diag(np.eye(n), np.zeros((1, 1)))
    ev = scipy.linalg.eigvals(M, N)
    zeros = ev[np.isfinite(ev) & (np.abs(ev) < 1e12)]
    # Gain: match the response at a frequency away from every root.
    w = np.exp(np.mean(np.log(np.abs(np.concatenate([poles, zeros, [1.0]])) + 1e-12))) * 1.2345
    h = sys.freqresp([w / (2 * np.pi)])[0, 0, 0]
    s = 1j * w
    rational = np.prod(s - zeros) / np.prod(s - poles)
    return zeros, poles, float(np.real(h / rational))


def equilibrating_scale(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Power-of-two state scaling d (x = diag(d) z) that equilibrates [[A, B], [C, 0]] (LAPACK gebal)."""
    n = A.shape[0]
    ny, nu = C.shape[0], B.shape[1]
    m = max(ny, nu)
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:n + nu] = B / max(np.abs(B).max(), 1e-300)
    big[n:n + ny, :n] = C / max(np.abs(C).max(), 1e-300)
    _, (scale, _perm) = scipy.linalg.matrix_balance(big, permute=False, separate=True)
    return scale[:n] / scale[n:].mean()


def structured_eigvals(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of A from its strongly connected components (see ``StateSpace.poles``).

    >>> A = np.array([[-1.0, 5.0], [0.0, -2.0]])
    >>> [float(v) for v in sorted(structured_eigvals(A).real)]
    [-2.0, -1.0]
    """
    A = np.asarray(A)
    if A.size == 0:
        return np.zeros(0, complex)
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    count, label = connected_components(csr_matrix(A != 0), directed=True, connection="strong")
    if count == 1:
        return np.linalg.eigvals(A).astype(complex)
    parts = []
    for k in range(count):
        idx = np.flatnonzero(label == k)
        parts.append(np.linalg.eigvals(A[np.ix_(idx, idx)]).astype(complex))
    return np.concatenate(parts)


def balanced_gramians(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Controllability and observability Gramians of a badly scaled stable system, accurately.

    A closed loop of ~100 states whose poles span eight decades, with nearly
    non-minimal states, defeats a plain Bartels-Stewart solve (tr(C W C^T)
    and tr(B^T Q B) then disagree by orders of magnitude).  We equilibrate
    [[A, B], [C, 0]], solve once, rescale the states by (W_ii / Q_ii)^(1/4)
    so that both Gramians have the same diagonal (a diagonal balancing),
    solve again and refine each solution once with its residual.  The two H2
    expressions then agree to about 2e-4, and with a converged frequency-
    domain integral to about 1e-4.

    Returns (A, B, C, W, Q, d): the rescaled system (x = diag(d) z), its
    Gramians, and d.
    """
    lyap = scipy.linalg.solve_continuous_lyapunov
    d = equilibrating_scale(A, B, C).astype(float)
    As, Bs, Cs = A / d[:, None] * d[None, :], B / d[:, None], C * d[None, :]
    W0, Q0 = lyap(As, -Bs @ Bs.T), lyap(As.T, -Cs.T @ Cs)
    e = (np.abs(np.diag(W0)) / np.maximum(np.abs(np.diag(Q0)), 1e-300)) ** 0.25
    e = np.clip(np.where(np.isfinite(e) & (e > 0), e, 1.0), 1e-6, 1e6)
    d = d * e
    As, Bs, Cs = A / d[:, None] * d[None, :], B / d[:, None], C * d[None, :]
    W, Q = lyap(As, -Bs @ Bs.T), lyap(As.T, -Cs.T @ Cs)
    W = W + lyap(As, -(As @ W + W @ As.T + Bs @ Bs.T))
    Q = Q + lyap(As.T, -(As.T @ Q + Q @ As + Cs.T @ Cs))
    return As, Bs, Cs, W, Q, d
