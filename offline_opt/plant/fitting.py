"""Noise colouring: stable, minimum-phase rational fits to amplitude spectra.

An ASD fixes only a magnitude.  For a stable, minimum-phase filter the phase
follows from the magnitude (Bode's gain-phase relation), so we

1. compute that phase with Bode's integral on a wide log grid
   (:func:`minimum_phase`),
2. fit a rational function to the complex response by vector fitting
   (Gustavsen & Semlyen 1999) with relative weights,
3. reflect any right-half-plane pole or zero into the left half plane (this
   leaves |H(j omega)| unchanged), and
4. refine the roots by least squares on the dB error, with a few Lawson
   re-weightings towards the worst points.

The order is raised until the worst error over the band is below the target
(1 dB by default).  Every fit reports its worst error in dB.

Examples
--------
>>> import numpy as np
>>> f = np.logspace(-2, 2, 161)
>>> asd = 1.0 / np.abs(1 + 1j * f / 0.3) / np.abs(1 + 1j * f / 30.0)
>>> fit = fit_asd("demo", lambda x: 1.0 / np.abs(1 + 1j * x / 0.3) / np.abs(1 + 1j * x / 30.0),
...               band_hz=(1e-2, 1e2), max_order=4)
>>> fit.worst_db < 0.1, fit.order
(True, 2)
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
import scipy.optimize

from offline_opt.statespace import StateSpace, ss_to_zpk, zpk_to_ss


@dataclasses.dataclass(frozen=True)
class AsdFit:
    """A fitted colouring filter: zeros and poles in rad/s, ``gain`` such that
    H(s) = gain * prod(s - z) / prod(s - p), and its error on the band."""

    name: str
    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    band_hz: tuple[float, float]
    f_hz: np.ndarray
    target: np.ndarray
    worst_db: float

    @property
    def order(self) -> int:
        return len(self.poles)

    def response(self, f_hz) -> np.ndarray:
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        num = np.prod(s[..., None] - self.zeros, axis=-1) if len(self.zeros) else np.ones_like(s)
        den = np.prod(s[..., None] - self.poles, axis=-1) if len(self.poles) else np.ones_like(s)
        return self.gain * num / den

    def ss(self, scale: float = 1.0) -> StateSpace:
        """State-space realisation of ``scale * H``."""
        return zpk_to_ss(self.zeros, self.poles, self.gain * scale)


def _phase_grid(f: np.ndarray, decades_pad: float = 4.0, per_decade: int = 60) -> np.ndarray:
    """The wide log grid on which :func:`minimum_phase` samples the magnitude for the phase at ``f``."""
    lo, hi = np.log10(f.min()) - decades_pad, np.log10(f.max()) + decades_pad
    return np.logspace(lo, hi, int(round((hi - lo) * per_decade)) + 1)


def evaluation_grids(band_hz, per_decade: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frequencies (Hz) at which :func:`fit_asd` evaluates its ASD, and nowhere else: the fit's grid,
    the grid four times denser on which its error is judged, and the phase's wide grid.

    A fit is a function of the ASD's values at these points (and of its keyword arguments), which is what
    lets :mod:`offline_opt.plant.fit_cache` key it by those values.

    >>> [g.size for g in evaluation_grids((1e-2, 1e2), 40)]
    [161, 641, 721]
    """
    lo, hi = band_hz
    f = np.logspace(np.log10(lo), np.log10(hi), int(round(np.log10(hi / lo) * per_decade)) + 1)
    f_chk = np.logspace(np.log10(lo), np.log10(hi), 4 * (f.size - 1) + 1)
    return f, f_chk, _phase_grid(f)


def minimum_phase(f_hz, asd_func: Callable, decades_pad: float = 4.0, per_decade: int = 60) -> np.ndarray:
    """Phase (rad) of the minimum-phase function with magnitude ``asd_func`` at ``f_hz``.

    Bode: phi(w0) = (1/pi) * integral dlnA/du * ln coth(|u|/2) du, u = ln(w/w0).
    The magnitude is sampled ``decades_pad`` decades beyond ``f_hz`` on both
    sides and continued with its end slopes; the kernel's log singularity is
    integrated analytically over the central cell.
    """
    f = np.asarray(f_hz, dtype=float)
    fg = _phase_grid(f, decades_pad, per_decade)
    u = np.log(fg)
    du = u[1] - u[0]
    L = np.log(np.asarray(asd_func(fg), dtype=float))
    slope = np.gradient(L, du)
    phase = np.empty(f.size)
    for i, fi in enumerate(f):
        v = np.abs(u - np.log(fi))
        with np.errstate(divide="ignore"):
            kern = np.log(1.0 / np.tanh(v / 2.0)) * du
        k0 = np.argmin(v)
        kern[k0] = du * (1.0 - np.log(du / 4.0))  # integral of -ln(|v|/2) over the cell
        # Tails beyond the grid: constant end slopes, kernel ~ 2 exp(-v).
        tail_lo = slope[0] * 2 * np.exp(-(np.log(fi) - u[0] + du / 2))
        tail_hi = slope[-1] * 2 * np.exp(-(u[-1] - np.log(fi) + du / 2))
        phase[i] = (np.dot(slope, kern) + tail_lo + tail_hi) / np.pi
    return phase


def _basis(s: np.ndarray, poles: list[complex]) -> np.ndarray:
    """Real-coefficient partial-fraction basis for VF: columns per real pole / complex pair."""
    cols = []
    for a in poles:
        if a.imag == 0:
            cols.append(1.0 / (s - a.real))
        else:
            cols.append(1.0 / (s - a) + 1.0 / (s - np.conj(a)))
            cols.append(1j / (s - a) - 1j / (s - np.conj(a)))
    return np.array(cols).T


def _state_blocks(poles: list[complex]) -> tuple[np.ndarray, np.ndarray]:
    n = sum(1 if a.imag == 0 else 2 for a in poles)
    A = np.zeros((n, n))
    b = np.zeros(n)
    i = 0
    for a in poles:
        if a.imag == 0:
            A[i, i] = a.real
            b[i] = 1.0
            i += 1
        else:
            A[i:i + 2, i:i + 2] = [[a.real, a.imag], [-a.imag, a.real]]
            b[i:i + 2] = [2.0, 0.0]
            i += 2
    return A, b


def _canonical(roots) -> list[complex]:
    out = []
    for r in roots:
        if abs(r.imag) <= 1e-8 * abs(r):
            out.append(complex(r.real, 0.0))
        elif r.imag > 0:
            out.append(complex(r))
    return out


def _lstsq_real(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    Mr = np.vstack([M.real, M.imag])
    rr = np.concatenate([rhs.real, rhs.imag])
    norms = np.linalg.norm(Mr, axis=0)
    norms[norms == 0] = 1.0
    sol = np.linalg.lstsq(Mr / norms, rr, rcond=None)[0]
    return sol / norms


def vector_fit(s: np.ndarray, H: np.ndarray, order: int, iterations: int = 20, weight=None,
               start: str = "complex") -> StateSpace:
    """Vector fitting of H(s) with ``order`` stable poles; returns the rational fit as a StateSpace.

    ``start`` chooses the initial poles: lightly damped complex pairs
    ("complex", Gustavsen's recommendation) or real poles ("real"), both
    log-spaced over the band.
    """
    wmin, wmax = np.abs(s).min(), np.abs(s).max()
    if start == "real":
        poles: list[complex] = [complex(-w, 0.0) for w in np.logspace(np.log10(wmin), np.log10(wmax), order)]
    else:
        betas = np.logspace(np.log10(wmin), np.log10(wmax), max(order // 2, 1))
        poles = [complex(-b / 100.0, b) for b in betas][: order // 2]
        if order % 2:
            poles.append(complex(-np.sqrt(wmin * wmax), 0.0))
    w = np.ones_like(np.abs(H)) if weight is None else weight
    for _ in range(iterations):
        Phi = _basis(s, poles)
        M = np.hstack([Phi, np.ones((s.size, 1)), -H[:, None] * Phi]) * w[:, None]
        sol = _lstsq_real(M, H * w)
        n = Phi.shape[1]
        ctil = sol[n + 1:]
        A, b = _state_blocks(poles)
        new = np.linalg.eigvals(A - np.outer(b, ctil))
        new = np.where(new.real > 0, -new.real + 1j * new.imag, new)
        new = np.where(np.abs(new.real) < 1e-6 * np.abs(new), -1e-6 * np.abs(new) + 1j * new.imag, new)
        poles = _canonical(new)
    Phi = _basis(s, poles)
    M = np.hstack([Phi, np.ones((s.size, 1))]) * w[:, None]
    sol = _lstsq_real(M, H * w)
    A, b = _state_blocks(poles)
    n = A.shape[0]
    sys = StateSpace(A, b.reshape(n, 1), sol[:n].reshape(1, n), [[sol[n]]])
    return sys


#: The least damping of a fitted root pair in the band (the ISI's modes have Q = 100, zeta = 0.005, and the
#: paper's diagonal xi follows them) and outside it.  Outside the band no data constrain a root, and without
#: a floor the fits put pairs of damping 1e-4 there to bend the slope at the band's edge (a 70 dB peak at
#: 3 mHz in the T240 fit), a peak the design pays for and that brought P's slowest pole to -2e-6 rad/s.
IN_BAND_MIN_DAMPING = 1.0e-3
OUT_OF_BAND_MIN_DAMPING = 0.05
_EDGE_WIDTH = 0.15  #: the floor's transition at the band's edges, in ln(omega) (about +-35 %)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def _floor_and_slope(u, band_w):
    """The damping floor at u = ln(wn) and its derivative d floor / d u."""
    sa = _sigmoid((u - np.log(band_w[0])) / _EDGE_WIDTH)
    sb = _sigmoid((np.log(band_w[1]) - u) / _EDGE_WIDTH)
    step = OUT_OF_BAND_MIN_DAMPING - IN_BAND_MIN_DAMPING
    return OUT_OF_BAND_MIN_DAMPING - step * sa * sb, -step * sa * sb * (sb - sa) / _EDGE_WIDTH


def min_pair_damping(wn, band_w) -> np.ndarray:
    """The damping floor of a root pair of natural frequency ``wn`` (rad/s) for a fit over ``band_w`` (rad/s):
    IN_BAND_MIN_DAMPING inside, OUT_OF_BAND_MIN_DAMPING outside, a smooth step at the edges."""
    return _floor_and_slope(np.log(np.asarray(wn, float)), band_w)[0]


def _roots_to_params(zeros, poles, band_w):
    """Stable/min-phase roots -> (layout, parameter vector); a pair as log wn and the logit of its damping's
    place between the floor (:func:`min_pair_damping`) and 1."""
    layout, params = [], []
    for kind, roots in (("z", zeros), ("p", poles)):
        for r in _canonical(np.asarray(roots, complex)):
            if r.imag == 0:
                layout.append((kind, 1))
                params.append(np.log(max(abs(r.real), 1e-9)))
            else:
                wn = abs(r)
                floor = float(min_pair_damping(wn, band_w))
                frac = min(max((-r.real / wn - floor) / (1 - floor), 1e-4), 0.999)
                layout.append((kind, 2))
                params += [np.log(wn), np.log(frac / (1 - frac))]
    return layout, np.array(params)


class _Layout:
    """Where each root's parameters sit in the vector of :func:`_roots_to_params`, as index arrays.

    Every evaluation of the refinement turns parameters into roots, a log magnitude and its derivatives;
    with the layout as arrays these are a few vectorised operations, not a Python loop over the roots.
    """

    def __init__(self, layout, band_w):
        self.layout = layout
        self.band_w = band_w
        starts = np.cumsum([0] + [n for _, n in layout])[:-1]
        real = [(k, s) for k, ((kind, n), s) in enumerate(zip(layout, starts)) if n == 1]
        pair = [(k, s) for k, ((kind, n), s) in enumerate(zip(layout, starts)) if n == 2]
        self.real_at = np.array([s for _, s in real], int)
        self.pair_at = np.array([s for _, s in pair], int)
        self.real_sign = np.array([1.0 if layout[k][0] == "z" else -1.0 for k, _ in real])
        self.pair_sign = np.array([1.0 if layout[k][0] == "z" else -1.0 for k, _ in pair])
        # the order of the roots as _params_to_roots lists them: entry by entry, a pair as (root, conjugate)
        order = {k: ("r", i) for i, (k, _) in enumerate(real)} | {k: ("p", i) for i, (k, _) in enumerate(pair)}
        self._zeros, self._poles = [], []
        for k, (kind, n) in enumerate(layout):
            which, i = order[k]
            target = self._zeros if kind == "z" else self._poles
            target.extend([(which, i, False)] if n == 1 else [(which, i, False), (which, i, True)])

    def _damping(self, params):
        """(wn, zeta, dzeta/dlog wn, dzeta/dp) of the pairs."""
        u, p = params[self.pair_at], params[self.pair_at + 1]
        wn = np.exp(u)
        floor, dfloor_du = _floor_and_slope(u, self.band_w)
        sp = _sigmoid(p)
        zeta = floor + (1 - floor) * sp
        return wn, zeta, dfloor_du * (1 - sp), (1 - floor) * sp * (1 - sp)

    def roots(self, params):
        """(real roots, pair roots with Im > 0) of a parameter vector."""
        real = -np.exp(params[self.real_at])
        wn, zeta, _, _ = self._damping(params)
        pair = -zeta * wn + 1j * wn * np.sqrt(np.maximum(1 - zeta**2, 0.0))
        return real, pair, wn, zeta

    def zeros_poles(self, params):
        real, pair, _, _ = self.roots(params)

        def pick(which, i, conj):
            return complex(real[i]) if which == "r" else complex(np.conj(pair[i]) if conj else pair[i])

        return (np.array([pick(*e) for e in self._zeros], complex), np.array([pick(*e) for e in self._poles], complex))

    def log_mag(self, s, params):
        """log |H(s)| / gain: sum over zeros minus sum over poles of log |s - root|."""
        real, pair, _, _ = self.roots(params)
        out = np.log(np.abs(s[:, None] - real[None, :])) @ self.real_sign
        # a conjugate pair: log|s - r| + log|s - conj r|
        both = np.log(np.abs(s[:, None] - pair[None, :])) + np.log(np.abs(s[:, None] - np.conj(pair)[None, :]))
        return out + both @ self.pair_sign

    def derivatives(self, s, params):
        """Columns d log|H(s_k)| / d params (dr/dlog p = r for a real root; log wn and the damping's logit for
        a pair, the floor's dependence on wn included)."""
        real = -np.exp(params[self.real_at])
        wn, zeta, dzeta_du, dzeta_dp = self._damping(params)
        J = np.zeros((s.size, params.size))
        J[:, self.real_at] = self.real_sign * np.real(-real / (s[:, None] - real))
        root = -zeta * wn + 1j * wn * np.sqrt(np.maximum(1 - zeta**2, 1e-300))
        dr_dzeta = -wn - 1j * wn * zeta / np.sqrt(np.maximum(1 - zeta**2, 1e-300))
        for offset, dr in ((0, root + dr_dzeta * dzeta_du), (1, dr_dzeta * dzeta_dp)):
            col = (np.real(-dr / (s[:, None] - root)) + np.real(-np.conj(dr) / (s[:, None] - np.conj(root))))
            J[:, self.pair_at + offset] = self.pair_sign * col
        return J


def _params_to_roots(layout, params, band_w):
    return _Layout(layout, band_w).zeros_poles(params)


def _log_mag(s, zeros, poles):
    out = np.sum(np.log(np.abs(s[:, None] - np.asarray(zeros, complex)[None, :])), axis=1) if len(zeros) else np.zeros(s.size)
    if len(poles):
        out = out - np.sum(np.log(np.abs(s[:, None] - np.asarray(poles, complex)[None, :])), axis=1)
    return out


def _refine(s, log_target, zeros, poles, rounds: int = 3):
    """Least squares on the log-magnitude error, then Lawson re-weighting towards minimax."""
    w = np.abs(s)
    band_w = (float(w.min()), float(w.max()))
    layout, x0 = _roots_to_params(zeros, poles, band_w)
    weights = np.ones(s.size)
    lo_b, hi_b = [], []
    for _kind, n in layout:
        lo_b.append(np.log(w.min() / 30.0))
        hi_b.append(np.log(w.max() * 10.0))
        if n == 2:  # the damping's place between its floor and 1, as a logit
            lo_b.append(-9.0)
            hi_b.append(7.0)
    lo_b, hi_b = np.array(lo_b), np.array(hi_b)
    x0 = np.clip(x0, lo_b + 1e-9, hi_b - 1e-9)

    lay = _Layout(layout, band_w)

    def resid(x, wt):
        e = log_target - lay.log_mag(s, x)
        return (e - np.average(e, weights=wt)) * np.sqrt(wt)

    def jac(x, wt):
        J = -lay.derivatives(s, x)
        J = J - np.average(J, axis=0, weights=wt)
        return J * np.sqrt(wt)[:, None]

    x = x0
    for _ in range(rounds):
        try:
            x = scipy.optimize.least_squares(resid, x, jac=jac, args=(weights,), bounds=(lo_b, hi_b),
                                             method="trf", max_nfev=30 * (len(x) + 1)).x
        except ValueError:
            break
        err = np.abs(log_target - lay.log_mag(s, x))
        err = np.abs(err - np.average(err, weights=weights))
        weights = weights * (err / max(err.mean(), 1e-12) + 0.1)
        weights /= weights.mean()
    return lay.zeros_poles(x)


def _drop_far_roots(zeros, poles, w_hi, factor: float = 1e3):
    """Remove roots far above the band: there they only scale the in-band gain.

    Far zeros go first; far poles only while the filter stays proper.
    """
    zeros = np.asarray(zeros, complex)
    poles = np.asarray(poles, complex)
    zeros = zeros[np.abs(zeros) < factor * w_hi]
    far = np.argsort(-np.abs(poles))
    keep = np.ones(poles.size, bool)
    for i in far:
        if np.abs(poles[i]) < factor * w_hi or keep.sum() - 1 < zeros.size:
            break
        if poles[i].imag != 0:
            partner = np.argmin(np.abs(poles - np.conj(poles[i])) + np.where(np.arange(poles.size) == i, np.inf, 0))
            if keep.sum() - 2 < zeros.size:
                break
            keep[partner] = False
        keep[i] = False
    return zeros, poles[keep]


def _finish(name, band, f, target, s, zeros, poles) -> AsdFit:
    """Gain and worst error, both on the (dense) check grid ``f``."""
    lt = np.log(target)
    lm = _log_mag(s, zeros, poles)
    # Minimax gain: centre the error band.
    e = lt - lm
    log_gain = 0.5 * (e.max() + e.min())
    worst = float(np.max(np.abs(e - log_gain)) * 20 / np.log(10))
    # Sign: the response at DC-side is positive real for a min-phase fit with positive gain.
    return AsdFit(name, np.asarray(zeros), np.asarray(poles), float(np.exp(log_gain)), band, f, target, worst)


def fit_asd(name: str, asd_func: Callable, band_hz=(1e-2, 1e2), target_db: float = 1.0,
            min_order: int = 1, max_order: int = 12, per_decade: int = 40,
            rolloff_poles: int = 0, rolloff_hz: float | None = None) -> AsdFit:
    """Fit a stable, minimum-phase, proper H with |H(j 2 pi f)| ~ asd_func(f) on ``band_hz``.

    Orders are tried from ``min_order`` up; the first whose worst error is below
    ``target_db`` is returned, otherwise the best one found.  ``rolloff_poles``
    distinct real poles from ``rolloff_hz`` up (default thirty times the band's top) are appended
    to make the filter strictly proper by that many orders; the fit compensates
    them in band, so the reported error includes them.
    """
    if rolloff_poles:
        # Distinct poles (f_r, 1.3 f_r, 1.69 f_r, ...): a repeated pole is a Jordan block.
        f_r = rolloff_hz or 30 * band_hz[1]
        f_rs = f_r * 1.3 ** np.arange(rolloff_poles)
        extra = lambda f: np.prod(np.abs(1 + 1j * np.asarray(f, float)[..., None] / f_rs), axis=-1)
        base = fit_asd(name, lambda f: np.asarray(asd_func(f), float) * extra(f),
                       band_hz, target_db, min_order, max_order, per_decade)
        w_rs = 2 * np.pi * f_rs
        poles = np.concatenate([base.poles, -w_rs.astype(complex)])
        return dataclasses.replace(base, poles=poles, gain=base.gain * float(np.prod(w_rs)),
                                   target=base.target / extra(base.f_hz))
    lo, hi = band_hz
    # The error is judged on a grid four times denser than the fit's, so that
    # a narrow feature between fit points cannot hide.
    f, f_chk, _ = evaluation_grids(band_hz, per_decade)
    target = np.asarray(asd_func(f), dtype=float)
    if not np.all(np.isfinite(target)) or np.any(target <= 0):
        raise ValueError(f"{name}: the ASD to fit has non-finite or non-positive values")
    target_chk = np.asarray(asd_func(f_chk), dtype=float)
    if not np.all(np.isfinite(target_chk)) or np.any(target_chk <= 0):
        raise ValueError(f"{name}: the ASD to fit has non-finite or non-positive values")
    s_chk = 2j * np.pi * f_chk
    scale = float(np.exp(np.mean(np.log(target))))
    phase = minimum_phase(f, lambda x: np.asarray(asd_func(x), float) / scale)
    s = 2j * np.pi * f
    H = target / scale * np.exp(1j * phase)
    best = None
    previous = None  # best fit of the order below, grown by one neutral root pair
    for order in range(min_order, max_order + 1):
        candidates = []
        for start in ("complex", "real"):
            try:
                sys = vector_fit(s, H, order, weight=1.0 / np.abs(H), start=start)
                zeros, poles, _ = ss_to_zpk(sys)
            except (np.linalg.LinAlgError, ValueError):
                continue
            zeros = np.where(zeros.real > 0, -zeros.real + 1j * zeros.imag, zeros)
            zeros = zeros[np.abs(zeros) < 1e3 * 2 * np.pi * hi]  # far zeros only shape beyond the band
            if len(zeros) <= len(poles):
                candidates.append((zeros, poles))
        if previous is not None and len(previous.poles) == order - 1:
            # A pole and a zero at the same place change nothing; refining from there
            # can only improve on the order below, where the worst error is.
            err = np.log(previous.target) - np.log(np.abs(previous.response(previous.f_hz)))
            w_bad = 2 * np.pi * previous.f_hz[np.argmax(np.abs(err))]
            candidates.append((np.append(previous.zeros, -w_bad * 1.01), np.append(previous.poles, -w_bad)))
        for zeros, poles in candidates:
            try:
                zeros, poles = _refine(s, np.log(target), zeros, poles)
            except (np.linalg.LinAlgError, ValueError):
                continue
            zeros, poles = _drop_far_roots(zeros, poles, 2 * np.pi * hi)
            fit = _finish(name, (lo, hi), f_chk, target_chk, s_chk, zeros, poles)
            if best is None or fit.worst_db < best.worst_db - 1e-9:
                best = fit
            if len(fit.poles) == order and (previous is None or len(previous.poles) != order
                                            or fit.worst_db < previous.worst_db):
                previous = fit
        if best is not None and best.worst_db <= target_db:
            return best
    if best is None:
        raise RuntimeError(f"{name}: no fit could be made")
    return best
