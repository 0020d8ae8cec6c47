"""Tunable fixed-order filters in a modal (parallel) form.

``K`` filters (K_x, K_theta) are proper:

    K(s) = kappa * (d + sum_real c p/(s + p) + sum_pairs w_n (c1 (s + sigma) - c2 w) / ((s + sigma)^2 + w^2))

``H`` filters (H_x, H_theta) are high-pass with the low-pass exactly 1 - H:

    L~(s) = the same sum without d,   L = L~ / L~(0),   H = 1 - L

so H(0) = 0, H(inf) = 1 and H + L = 1 by construction.  Poles are
parametrised by log(p), log(sigma), log(w) (always stable), residues by
numbers of order one (scaled by the pole frequency, and by ``kappa``), which
keeps the optimisation well scaled.  Every quantity is analytic in the
parameters: the frequency response, its Jacobian, and the state-space
matrices (also for complex parameters, so the complex step differentiates
them exactly).

Examples
--------
>>> import numpy as np
>>> h = TunableFilter.blend_from_poles([-2 * np.pi * 0.1], zeros_at_origin=1)
>>> f = np.array([1e-4, 0.1, 1e3])
>>> np.round(np.abs(h.response(h.params, f)), 3)
array([0.001, 0.707, 1.   ])
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.statespace import StateSpace

LOG_W_MIN = np.log(2 * np.pi * 1e-4)
LOG_W_MAX = np.log(2 * np.pi * 300.0)  # below the node's Nyquist frequency at 1024 Hz


@dataclasses.dataclass
class TunableFilter:
    """A fixed-order filter: structure (how many real poles and pairs), kind, scale and parameters."""

    kind: str  # "K" or "H"
    n_real: int
    n_pairs: int
    kappa: float
    params: np.ndarray

    @property
    def order(self) -> int:
        return self.n_real + 2 * self.n_pairs

    @property
    def n_params(self) -> int:
        return 2 * self.n_real + 4 * self.n_pairs + (1 if self.kind == "K" else 0)

    def bounds(self) -> list[tuple[float | None, float | None]]:
        b = []
        for _ in range(self.n_real):
            b += [(LOG_W_MIN, LOG_W_MAX), (None, None)]
        for _ in range(self.n_pairs):
            b += [(LOG_W_MIN, LOG_W_MAX), (LOG_W_MIN, LOG_W_MAX), (None, None), (None, None)]
        if self.kind == "K":
            b.append((None, None))
        return b

    # -- pieces -------------------------------------------------------------------------------
    def _unpack(self, th):
        reals, pairs, i = [], [], 0
        for _ in range(self.n_real):
            reals.append((np.exp(th[i]), th[i + 1]))
            i += 2
        for _ in range(self.n_pairs):
            pairs.append((np.exp(th[i]), np.exp(th[i + 1]), th[i + 2], th[i + 3]))
            i += 4
        d = th[i] if self.kind == "K" else 0.0
        return reals, pairs, d

    def _sum_and_jac(self, th, s):
        """sum of modal terms S(s) (without kappa and d) and dS/dparams, shape (nf, n_params)."""
        reals, pairs, _ = self._unpack(th)
        S = np.zeros(s.shape, dtype=complex)
        J = np.zeros(s.shape + (self.n_params,), dtype=complex)
        i = 0
        for p, c in reals:
            t = p / (s + p)
            S = S + c * t
            J[:, i] = c * t * s / (s + p)  # d/dlog p of c p/(s+p) = c p s/(s+p)^2
            J[:, i + 1] = t
            i += 2
        for sg, w, c1, c2 in pairs:
            wn = np.sqrt(sg**2 + w**2)
            den = (s + sg) ** 2 + w**2
            num = c1 * (s + sg) - c2 * w
            term = wn * num / den
            S = S + term
            # d/dlog sigma and d/dlog w (chain rule through wn, num and den)
            dwn_ds, dwn_dw = sg**2 / wn, w**2 / wn
            dnum_ds, dnum_dw = c1 * sg, -c2 * w
            dden_ds, dden_dw = 2 * (s + sg) * sg, 2 * w**2
            J[:, i] = dwn_ds * num / den + wn * dnum_ds / den - term * dden_ds / den
            J[:, i + 1] = dwn_dw * num / den + wn * dnum_dw / den - term * dden_dw / den
            J[:, i + 2] = wn * (s + sg) / den
            J[:, i + 3] = -wn * w / den
            i += 4
        return S, J

    def response(self, th, f_hz) -> np.ndarray:
        return self.response_and_jac(th, f_hz)[0]

    def response_and_jac(self, th, f_hz):
        """Response on f_hz and its Jacobian w.r.t. the parameters, shapes (nf,) and (nf, n_params)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        S, J = self._sum_and_jac(th, s)
        if self.kind == "K":
            J[:, -1] = 1.0
            return self.kappa * (S + th[-1]), self.kappa * J
        S0, J0 = self._sum_and_jac(th, np.zeros(1))
        S0, J0 = S0[0], J0[0]
        L = S / S0
        JL = J / S0 - np.outer(S, J0) / S0**2
        return 1.0 - L, -JL

    def ss(self, th=None) -> StateSpace:
        """State-space realisation (complex-step safe: no abs, no conjugation)."""
        th = self.params if th is None else th
        reals, pairs, d = self._unpack(th)
        n = self.order
        dtype = np.result_type(np.asarray(th).dtype, float)
        A = np.zeros((n, n), dtype=dtype)
        B = np.zeros((n, 1), dtype=dtype)
        C = np.zeros((1, n), dtype=dtype)
        i = 0
        for p, c in reals:
            A[i, i] = -p
            B[i, 0] = 1.0
            C[0, i] = c * p
            i += 1
        for sg, w, c1, c2 in pairs:
            wn = np.sqrt(sg**2 + w**2)
            A[i:i + 2, i:i + 2] = [[-sg, w], [-w, -sg]]
            B[i, 0] = 1.0
            C[0, i:i + 2] = [wn * c1, wn * c2]
            i += 2
        if self.kind == "K":
            return _RawSS(A, B, self.kappa * C, np.array([[self.kappa * d]], dtype=dtype))
        S0 = -(C @ np.linalg.solve(A, B))[0, 0]  # L~(0) = -C A^-1 B
        return _RawSS(A, B, -C / S0, np.array([[1.0]], dtype=dtype))

    def zpk(self, th=None):
        from offline_opt.statespace import ss_to_zpk

        sys = self.ss(th)
        return ss_to_zpk(StateSpace(sys.A.real, sys.B.real, sys.C.real, sys.D.real))

    # -- construction ---------------------------------------------------------------------------
    def with_added_real_mode(self, pole_rad_s: float, residue: float = 0.0) -> "TunableFilter":
        """This filter with one more real pole at -pole_rad_s (order + 1), its residue ``residue``.

        With residue 0 the response is this filter's exactly (the new mode is unobservable: a section whose
        pole equals its zero), so a design of order n is also one of order n + 1 with the same cost: the
        order sweep's continuation starts there.  For an H filter the added term joins L~ and L~(0) alike.

        >>> k = TunableFilter.from_zpk("K", [-1.0], [-2.0, -30.0], 5.0)
        >>> k1 = k.with_added_real_mode(10.0)
        >>> f = np.array([0.01, 1.0, 100.0])
        >>> k1.order, bool(np.allclose(k1.response(k1.params, f), k.response(k.params, f), rtol=1e-14))
        (3, True)
        """
        if not pole_rad_s > 0:
            raise ValueError(f"pole_rad_s must be > 0, got {pole_rad_s}")
        log_p = float(np.clip(np.log(pole_rad_s), LOG_W_MIN, LOG_W_MAX))
        cut = 2 * self.n_real
        params = np.concatenate([self.params[:cut], [log_p, residue], self.params[cut:]])
        return TunableFilter(self.kind, self.n_real + 1, self.n_pairs, self.kappa, params)

    def pole_frequencies_rad_s(self) -> np.ndarray:
        """|p| of every pole (rad/s)."""
        reals, pairs, _ = self._unpack(self.params)
        return np.array([p for p, _c in reals] + [np.hypot(sg, w) for sg, w, _a, _b in pairs])

    @classmethod
    def from_zpk(cls, kind: str, zeros, poles, gain: float, kappa: float | None = None) -> "TunableFilter":
        """Modal parameters of a rational filter with distinct, stable poles (partial fractions)."""
        poles = np.asarray(poles, dtype=complex)
        zeros = np.asarray(zeros, dtype=complex)
        if np.any(poles.real >= 0):
            raise ValueError("poles must be stable")

        def value(s):
            return gain * np.prod(s - zeros) / np.prod(s - poles)

        reals = [p for p in poles if abs(p.imag) < 1e-12 * abs(p)]
        pairs = [p for p in poles if p.imag > 1e-12 * abs(p)]
        d = gain if len(zeros) == len(poles) else 0.0
        kappa = kappa if kappa is not None else max(abs(value(0.0)), abs(d), 1e-12)
        th = []
        for p in reals:
            others = np.array([q for q in poles if q is not p and q != p])
            r = gain * np.prod(p - zeros) / np.prod(p - others)
            th += [np.log(-p.real), float(np.real(r)) / (kappa * -p.real)]
        for p in pairs:
            others = np.array([q for q in poles if q != p])
            r = gain * np.prod(p - zeros) / np.prod(p - others)
            sg, w = -p.real, p.imag
            wn = abs(p)
            th += [np.log(sg), np.log(w), 2 * r.real / (kappa * wn), 2 * r.imag / (kappa * wn)]
        if kind == "K":
            th.append(d / kappa)
        return cls(kind, len(reals), len(pairs), float(kappa), np.array(th, dtype=float))

    @classmethod
    def blend_from_poles(cls, poles, zeros_at_origin: int = 1) -> "TunableFilter":
        """Complementary pair with the given distinct poles and H ~ s^m at low frequency (Sekiguchi-type).

        L = N/D with D = prod(s - p) and N the first m Taylor terms of D, so
        H = 1 - L = (D - N)/D has m zeros at the origin and L rolls off with
        order n - m + 1.
        """
        poles = np.asarray(poles, dtype=complex)
        n = len(poles)
        m = int(np.clip(zeros_at_origin, 1, n))
        D = np.real(np.poly(poles))  # highest power first
        N = np.zeros_like(D)
        N[-m:] = D[-m:]
        zeros = np.roots(np.trim_zeros(N, "f")) if m > 1 else np.array([])
        gain = N[np.nonzero(N)[0][0]]
        return cls.from_zpk("H", zeros, poles, gain, kappa=1.0)


@dataclasses.dataclass(frozen=True)
class _RawSS:
    """A, B, C, D without StateSpace's float conversion (complex-step safe)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def nstates(self):
        return self.A.shape[0]

    def real(self) -> StateSpace:
        return StateSpace(self.A.real, self.B.real, self.C.real, self.D.real)
