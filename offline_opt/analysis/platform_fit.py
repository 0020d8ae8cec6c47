"""The ISI's physical parameters fitted to a measured actuator-to-platform response, with their uncertainty.

The model is the graph's own platform: the ISI x-theta pair (:mod:`offline_opt.models.isi`) sampled by
zero-order hold at the node rate (:func:`offline_opt.plant.discretise.zoh_platform_matrices`), from the
force and torque held over each sample to x and theta, P(z) = C (zI - A)^-1 B.  The fit moves k_xx,
k_zz, m_u, J_yy and the modal damping ratio (the geometry, m_s and g stay as configured: with these
two responses they cannot be told apart from the stiffnesses) to minimise

    sum over bins and elements |ln(P_measured / P_model)|^2 / sigma^2,

the log-ratio's real part the error in ln magnitude, its imaginary part the phase error (rad), sigma
each element's relative random error (:func:`~offline_opt.analysis.frequency_response.joint_input_output`;
open, one input a bag, Bendat and Piersol's eq. 9.90).  The parameters are
fitted in their logarithms (they are positive, and of six decades), by ``scipy.optimize.least_squares``;
their standard errors are the square roots of the diagonal of (J^T J)^-1, scaled by the reduced
chi-square when it is above 1.  Neighbouring Welch bins are correlated (the Hann window's main lobe
spans about 2 bins), so the errors are lower bounds by up to about sqrt(2).

Examples
--------
>>> import dataclasses, numpy as np
>>> from offline_opt.models.configuration import load_configuration
>>> isi = load_configuration("omnisens").isi
>>> f = np.geomspace(0.1, 100.0, 200)
>>> truth = dataclasses.replace(isi, k_xx=1.1 * isi.k_xx, m_u=0.95 * isi.m_u)
>>> fit = fit_platform(f, sampled_actuator_response(truth, 1024.0, f), np.full((200, 2), 1e-3), isi, 1024.0)
>>> round(fit.params.k_xx / truth.k_xx, 6), round(fit.params.m_u / truth.m_u, 6)
(1.0, 1.0)
"""
from __future__ import annotations

import dataclasses

import numpy as np

from offline_opt.models.isi import IsiParams
from offline_opt.runtime.excitation import ACTUATOR_CHANNELS

FITTED = ("k_xx", "k_zz", "m_u", "J_yy", "damping_ratio")
ACTUATORS = tuple(ACTUATOR_CHANNELS)  #: the platform's inputs, in its B's order


def sampled_actuator_response(params: IsiParams, fs: float, f_hz: np.ndarray, columns=(0, 1)) -> np.ndarray:
    """P(e^{j 2 pi f / fs}) from [force_x, tau_y] (the ``columns`` asked) to [x, theta]: shape (nf, 2, len(columns))."""
    from offline_opt.plant.discretise import zoh_platform_matrices

    A, B, C = zoh_platform_matrices(params, fs)
    Ba = B[:, [2 + c for c in columns]]
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) / fs)
    eye = np.eye(A.shape[0])
    return np.stack([C @ np.linalg.solve(zk * eye - A, Ba) for zk in z])


@dataclasses.dataclass(frozen=True)
class PlatformFit:
    params: IsiParams  #: the configured parameters with the fitted ones replaced
    relative_std: dict  #: name -> standard error / value
    chi2_reduced: float
    bins: int  #: frequency bins that entered the fit
    residual_db_max: float  #: the worst |measured / fitted| over the fitted bins, dB
    residual_deg_max: float  #: the worst phase error there, degrees


def fit_platform(f_hz: np.ndarray, measured: np.ndarray, sigma: np.ndarray, start: IsiParams, fs: float,
                 columns=(0, 1)) -> PlatformFit:
    """Fit :data:`FITTED` to ``measured`` (nf, 2, len(columns)) from ``start``.

    ``sigma``: the relative random error of each element's estimate at each bin, (nf, 2, len(columns)), or
    (nf, 2) for one value per output.  Bins with a non-finite estimate or sigma are left out.
    """
    import scipy.optimize

    f_hz = np.asarray(f_hz, float)
    measured = np.asarray(measured, complex)
    sigma = np.asarray(sigma, float)
    sigma = np.broadcast_to(sigma[:, :, None] if sigma.ndim == 2 else sigma, measured.shape)
    use = np.isfinite(measured) & np.isfinite(sigma) & (sigma > 0) & (measured != 0)
    bins = int(np.count_nonzero(np.any(use, axis=(1, 2))))
    if bins < len(FITTED):
        raise ValueError(f"only {bins} usable frequency bins for {len(FITTED)} parameters")
    x0 = np.log([getattr(start, name) for name in FITTED])

    def params_of(x):
        return dataclasses.replace(start, **{name: float(np.exp(v)) for name, v in zip(FITTED, x)})

    def residual(x):
        try:
            model = sampled_actuator_response(params_of(x), fs, f_hz, columns)
        except ValueError:  # a step that makes the platform unstable (k_theta <= 0): far from the data
            return np.full(2 * int(np.count_nonzero(use)), 1e6)
        r = np.log(measured[use] / model[use]) / sigma[use]
        return np.concatenate([r.real, r.imag])

    sol = scipy.optimize.least_squares(residual, x0, x_scale=1.0, method="trf", xtol=1e-12, ftol=1e-12,
                                       gtol=1e-12, max_nfev=200)
    dof = max(1, sol.fun.size - len(FITTED))
    chi2 = float(sol.fun @ sol.fun / dof)
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * max(1.0, chi2)
        rel = np.sqrt(np.maximum(np.diag(cov), 0.0))  # std of ln(value) = relative std
    except np.linalg.LinAlgError:
        rel = np.full(len(FITTED), np.inf)
    fitted = params_of(sol.x)
    ratio = measured[use] / sampled_actuator_response(fitted, fs, f_hz, columns)[use]
    return PlatformFit(fitted, {n: float(v) for n, v in zip(FITTED, rel)}, chi2, bins,
                       float(np.max(np.abs(20 * np.log10(np.abs(ratio))))),
                       float(np.max(np.abs(np.degrees(np.angle(ratio))))))


def response_error(measured: np.ndarray, model: np.ndarray, use: np.ndarray) -> tuple[float, float]:
    """The worst magnitude (dB) and phase (degrees) error of ``measured`` against ``model`` where ``use``."""
    ratio = np.asarray(measured)[use] / np.asarray(model)[use]
    if ratio.size == 0:
        return float("nan"), float("nan")
    return (float(np.max(np.abs(20 * np.log10(np.abs(ratio))))),
            float(np.max(np.abs(np.degrees(np.angle(ratio))))))
