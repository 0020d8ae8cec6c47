"""Frequency responses from an excitation: the H1 and H2 estimators, the coherence, and the closed loop's plant.

Every spectrum is an average of segments by ``scipy.signal.csd``, with one of two two estimators (:class:`Estimator`):

* :meth:`Estimator.welch` for a random excitation: Hann windows of ``nperseg`` samples, half
  overlapping, each segment's mean removed, ``2 n / nperseg - 1`` averages.  Its window biases the
  estimate where the response changes within a few bins (Bendat and Piersol Sec. 9.1.4): at the ISI's
  modes (a half-power bandwidth of 0.011 Hz at Q 100) by several dB with 64 s segments.
* :meth:`Estimator.periodic` for a periodic excitation (the swept sine): rectangular windows of exactly
  one period, after ``settle`` periods left out for the start-up transient.  A periodic signal has no
  leakage in them, so the estimate is exact at every bin k / period up to the noise (Pintelon and
  Schoukens, *System Identification: A Frequency Domain Approach*, 2nd ed., 2012, Sec. 2.2).

The estimator's variance falls as 1 / averages.  With ``S_xy = csd(x, y)`` (the average of conj(X) Y):

* H1 = S_xy / S_xx: unbiased by noise on the output (the usual one; Bendat and Piersol, *Random Data*,
  4th ed., 2010, Sec. 9.2.3, eq. 9.62);
* H2 = S_yy / S_yx: unbiased by noise on the input (ibid.); H1 <= |H| <= H2 in magnitude, and
  |H1 / H2| is the coherence;
* coherence gamma^2 = |S_xy|^2 / (S_xx S_yy) (``scipy.signal.coherence``'s definition);
* the random error of |H| has the standard deviation sqrt(1 - gamma^2) / (|gamma| sqrt(2 averages))
  (ibid., eq. 9.90), which also bounds the phase's, in radians (eq. 9.91).

With the loop closed, the platform's input u is the controller's command plus the excitation r, and u
is correlated with every disturbance the sensors see.  H1 from u to y would then be biased; the joint
input-output method (Ljung, *System Identification*, 2nd ed., 1999, Sec. 13.5) is not: with r
uncorrelated with every disturbance, S_ry = P S_ru, so P = S_ry S_ru^-1, given as many independent
excitations as P has inputs.  Open, u = r on the excited channels and this is H1.

Examples
--------
>>> import numpy as np, scipy.signal
>>> rng = np.random.default_rng(0)
>>> r = rng.standard_normal(2**16)
>>> b, a = scipy.signal.butter(2, 0.1)
>>> y = scipy.signal.lfilter(b, a, r)
>>> est = siso_response(r, y, fs=1.0, estimator=Estimator.welch(1024))
>>> w, h = scipy.signal.freqz(b, a, worN=est.f_hz[1:50], fs=1.0)
>>> bool(np.max(np.abs(est.h1[1:50] / h - 1)) < 0.01), est.averages   # Welch: a bias of ~0.3 % here
(True, 127)
"""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Estimator:
    """How the spectra are averaged: the window, the segment, the overlap, and the samples left out first."""

    window: str
    nperseg: int
    noverlap: int
    skip: int = 0  #: samples left out at the start (the periodic estimator's settling periods)
    detrend: str | bool = "constant"

    @classmethod
    def welch(cls, nperseg: int) -> "Estimator":
        """Hann, half overlapping, the segments' means removed: for a random excitation."""
        return cls(window="hann", nperseg=int(nperseg), noverlap=int(nperseg) // 2)

    @classmethod
    def periodic(cls, period: int, settle: int) -> "Estimator":
        """Rectangular windows of one ``period`` (samples), after ``settle`` periods: for a periodic excitation."""
        return cls(window="boxcar", nperseg=int(period), noverlap=0, skip=int(settle) * int(period), detrend=False)

    def averages(self, n: int) -> int:
        """Segments averaged over a record of n samples."""
        n -= self.skip
        step = self.nperseg - self.noverlap
        return max(0, (n - self.nperseg) // step + 1)

    def describe(self) -> str:
        return (f"{self.window} windows of {self.nperseg} samples, {self.noverlap} overlapping, "
                f"the first {self.skip} samples left out")

    def csd(self, x, y, fs: float):
        import scipy.signal

        return scipy.signal.csd(x[self.skip:], y[self.skip:], fs=fs, window=self.window, nperseg=self.nperseg,
                                noverlap=self.noverlap, detrend=self.detrend, scaling="density", axis=0)

    def matrix(self, a: np.ndarray, b: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
        """(f_hz, S) for the columns of ``a`` (n, i) and ``b`` (n, j): S[:, i, j] = E[conj(A_i) B_j], in one call."""
        return self.csd(a[:, :, None], b[:, None, :], fs)


@dataclasses.dataclass(frozen=True)
class SisoResponse:
    """One excitation to one channel: H1, H2 and the coherence on ``f_hz``, from ``averages`` segments."""

    f_hz: np.ndarray
    h1: np.ndarray
    h2: np.ndarray
    coherence: np.ndarray
    averages: int


def random_error(coherence: np.ndarray, averages: int) -> np.ndarray:
    """sqrt(1 - gamma^2) / (|gamma| sqrt(2 averages)): the relative random error of |H| (Bendat and Piersol eq. 9.90)."""
    c = np.clip(np.asarray(coherence, float), 1e-12, 1.0)
    return np.sqrt(1.0 - c) / (np.sqrt(c) * np.sqrt(2.0 * max(1, averages)))


def _check(estimator: Estimator, n: int) -> None:
    if estimator.averages(n) < 1:
        raise ValueError(f"{n} samples hold no whole segment of {estimator.nperseg} after the first "
                         f"{estimator.skip} left out")


def siso_response(x: np.ndarray, y: np.ndarray, fs: float, estimator: Estimator) -> SisoResponse:
    """H1, H2 and the coherence from input ``x`` to output ``y`` (same length, same rate)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-D and of one length (got {x.shape}, {y.shape})")
    _check(estimator, x.size)
    f, sxx = estimator.csd(x, x, fs)
    _, syy = estimator.csd(y, y, fs)
    _, sxy = estimator.csd(x, y, fs)
    sxx, syy = sxx.real, syy.real
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = sxy / sxx
        h2 = syy / np.conj(sxy)
        coherence = np.abs(sxy) ** 2 / (sxx * syy)
    return SisoResponse(f, h1, h2, np.clip(np.nan_to_num(coherence), 0.0, 1.0), estimator.averages(x.size))


@dataclasses.dataclass(frozen=True)
class CrossSpectra:
    """The spectra of one record that the joint input-output method needs: excitations r, inputs u, outputs y."""

    f_hz: np.ndarray
    s_rr: np.ndarray  #: (nf, m, m)
    s_ru: np.ndarray  #: (nf, m, k), [i, j] = E[conj(R_i) U_j]
    s_ry: np.ndarray  #: (nf, m, p)
    s_yy: np.ndarray  #: (nf, p), real
    s_uu: np.ndarray  #: (nf, k, k): with s_uy, the equation error's power (joint_input_output's errors)
    s_uy: np.ndarray  #: (nf, k, p), [i, j] = E[conj(U_i) Y_j]
    averages: int

    def coherence(self) -> np.ndarray:
        """(nf, p): each output's multiple coherence with all the excitations, v^H S_rr^-1 v / S_yy with
        v = S_ry[:, j] (the share of its power they explain; Bendat and Piersol Sec. 7.3.3)."""
        rr_inv = np.linalg.pinv(self.s_rr)
        explained = np.real(np.einsum("nip,nil,nlp->np", np.conj(self.s_ry), rr_inv, self.s_ry))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.clip(np.where(self.s_yy > 0, explained / self.s_yy, 0.0), 0.0, 1.0)


def cross_spectra(r: np.ndarray, u: np.ndarray, y: np.ndarray, fs: float, estimator: Estimator) -> CrossSpectra:
    """``r`` (n, m), ``u`` (n, k), ``y`` (n, p): their spectra with the excitations (1-D arrays are one column).

    Each excitation is taken at unit RMS: an instrument's scale cancels from P = S_ry S_ru^-1 and from its
    error, and excitations in N and in rad (ten decades apart) would otherwise make S_rr singular to
    working precision.
    """
    r, u, y = (np.asarray(a, float).reshape(len(a), -1) for a in (r, u, y))
    if not len(r) == len(u) == len(y):
        raise ValueError(f"r, u and y must be of one length (got {len(r)}, {len(u)}, {len(y)})")
    rms = np.sqrt(np.mean(r**2, axis=0))
    r = r / np.where(rms > 0, rms, 1.0)
    _check(estimator, len(r))
    f, s_rr = estimator.matrix(r, r, fs)
    s_ru, s_ry = estimator.matrix(r, u, fs)[1], estimator.matrix(r, y, fs)[1]
    s_uu, s_uy = estimator.matrix(u, u, fs)[1], estimator.matrix(u, y, fs)[1]
    s_yy = np.real(np.diagonal(estimator.matrix(y, y, fs)[1], axis1=1, axis2=2))
    return CrossSpectra(f, s_rr, s_ru, s_ry, s_yy, s_uu, s_uy, estimator.averages(len(r)))


def joint_input_output(records: list[CrossSpectra]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant from u to y, from one or more records on one frequency grid: P = S_ry S_ru^-1 per bin.

    Each record's rows (its excitations) are stacked, so two runs that each excite one input give the
    whole plant; with more rows than inputs it is the least-squares solution.  Returns P (nf, p, k), its
    rank per bin (k where every input was excited independently), and each element's relative random
    error (nf, p, k).  The error is the instrumental-variable estimator's (Soderstrom and Stoica, *System
    Identification*, 1989, Sec. 8.2): for output a, Cov(P[a, :]) = (Z^H W_a Z)^-1 / 2 with Z = S_ru and
    W_a the block diagonal of n_i S_rr,i^-1 / S_vv,i,a over the records (n_i its averages, S_vv the
    power of the equation error v = y_a - P[a, :] u, from S_yy, S_uy and S_uu).  With one input excited in the open this is
    Bendat and Piersol's sqrt(1 - gamma^2) / (|gamma| sqrt(2 n)); in a closed loop it also carries what the
    coherence does not see: a small element found as the difference of two large loop terms.
    """
    f = records[0].f_hz
    if any(rec.f_hz.shape != f.shape or not np.allclose(rec.f_hz, f) for rec in records):
        raise ValueError("the records' frequency grids differ (another rate or segment length)")
    s_ru = np.concatenate([rec.s_ru for rec in records], axis=1)
    s_ry = np.concatenate([rec.s_ry for rec in records], axis=1)
    nf, p, k = f.size, s_ry.shape[2], s_ru.shape[2]
    plant = np.empty((nf, p, k), complex)
    rank = np.empty(nf, int)
    for n in range(nf):
        # Y = P U  =>  E[conj(R_i) Y] = P E[conj(R_i) U]: s_ry (m x p) = s_ru (m x k) P^T
        pt, _, rank[n], _ = np.linalg.lstsq(s_ru[n], s_ry[n], rcond=1e-9)
        plant[n] = pt.T
    # the equation error's power in each record: E|y_a - P[a, :] u|^2 (in a closed loop the disturbance itself,
    # not the part of y that the loop left of it)
    blocks = []
    for rec in records:
        cross = np.real(np.einsum("nab,nba->na", np.conj(plant), rec.s_uy))  # sum_b conj(P_ab) S_uy[b, a]
        quad = np.real(np.einsum("nab,nbc,nac->na", np.conj(plant), rec.s_uu, plant))
        v = np.maximum(rec.s_yy - 2.0 * cross + quad, 1e-300)
        blocks.append((np.linalg.pinv(rec.s_rr), v, max(1, rec.averages)))
    sigma = np.full((nf, p, k), np.inf)
    sizes = [rec.s_rr.shape[1] for rec in records]
    for a in range(p):
        w = np.zeros((nf, sum(sizes), sum(sizes)), complex)
        at = 0
        for (rr_inv, v, n_avg), m in zip(blocks, sizes):
            w[:, at:at + m, at:at + m] = n_avg * rr_inv / v[:, a, None, None]
            at += m
        info = np.einsum("nij,nil,nlk->njk", np.conj(s_ru), w, s_ru)  # Z^H W Z
        full = rank == k
        cov = np.full((nf, k, k), np.inf, complex)
        cov[full] = np.linalg.inv(info[full])
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma[:, a, :] = np.sqrt(np.maximum(np.real(np.diagonal(cov, axis1=1, axis2=2)), 0.0) / 2.0) / np.abs(
                plant[:, a, :])
    return plant, rank, sigma


def equivalent_coherence(sigma: np.ndarray, averages: int) -> np.ndarray:
    """The coherence that gives the relative random error ``sigma`` with ``averages`` (Bendat and Piersol eq.
    9.90 inverted): 1 / (1 + 2 averages sigma^2).  A closed loop's elements are judged by it."""
    return 1.0 / (1.0 + 2.0 * max(1, averages) * np.asarray(sigma, float) ** 2)
