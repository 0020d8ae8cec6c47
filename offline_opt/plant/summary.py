"""The model summary that ``etiso models`` prints: one JSON-ready dict per configuration."""
from __future__ import annotations

import numpy as np

from .genplant import GeneralizedPlant
from offline_opt.models.ground import peterson_displacement_asd
from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.spectra import XI_BANDS, band_rms_of

COMPARE_HZ = (0.1, 0.2, 1.0, 10.0)


def model_summary(gp: GeneralizedPlant, models: NoiseModels) -> dict:
    cfg = gp.config
    isi = models.isi
    P = gp.ss
    poles = gp.poles()
    try:
        hsv = P.hankel_singular_values()
        hsv_span = [float(hsv[0]), float(hsv[-1])]
    except ValueError:  # the whole A's computed eigenvalues can stray across the axis (see GeneralizedPlant.poles)
        hsv_span = None
    lo, hi = cfg.fit.band_hz
    f_band = np.logspace(np.log10(lo), np.log10(hi), 401)
    nlnm, nhnm = peterson_displacement_asd(COMPARE_HZ)
    ground = models.ground("x", COMPARE_HZ)
    out = {
        "config": cfg.name,
        "path": cfg.path,
        "isi": {
            "modes_hz": isi.modes_hz(),
            "k_theta_N_m_per_rad": isi.k_theta,
            "h_m": isi.h,
            "h_s_m": isi.h_s,
            "damping_ratio": cfg.isi.damping_ratio,
        },
        "plant": {
            "states": P.nstates,
            "inputs": list(gp.inputs),
            "outputs": list(gp.outputs),
            "stable": bool(np.all(poles.real < 0)),
            "pole_span_rad_s": [float(np.abs(poles).min()), float(np.abs(poles).max())],
            "cond_A": float(np.linalg.cond(P.A)),
            "hankel_singular_values_max_min": hsv_span,
            "conditioning": "diagonal (power-of-two) equilibration of [[A, B], [C, 0]]; Gramian balancing is not "
                            "used because the Hankel singular values span ~1e12 (nearly non-minimal states)",
            "block_states": {k: b.nstates for k, b in gp.blocks.items() if k not in ("G_ground", "p_coupled", "ground_x", "ground_theta")},
            "units": {"theta, y1, y2, u1": "nrad", "x, y3, y4, u3": "nm", "u2": "nrad/s^2 (torque = J_yy u2 1e-9)",
                      "u4": "nm/s^2 (force = m_u u4 1e-9)", "z1, z2, w": "dimensionless"},
            "to_si": gp.to_si,
        },
        "fits": {name: round(fit.worst_db, 4) for name, fit in gp.fits.items()},
        "fits_units": "worst error in dB over each fit's band (fit_bands_hz)",
        "fit_bands_hz": {name: [float(v) for v in fit.band_hz] for name, fit in gp.fits.items()},
        "fit_orders": {name: fit.order for name, fit in gp.fits.items()},
        "fit_band_hz": [lo, hi],
        "exact_blocks": ["lambda_x (designed lag, not fitted)", "G~ and p (ISI model)", "T (tilt coupling)"],
        "oustaloup": {"alpha": gp.weight_alpha.alpha, "order": gp.weight_alpha.order,
                      "worst_db_in_band": gp.weight_alpha.worst_db(f_band)},
        "ground_vs_peterson": [
            {"f_hz": f, "model_m_rtHz": float(g), "nlnm_m_rtHz": float(a), "nhnm_m_rtHz": float(b)}
            for f, g, a, b in zip(COMPARE_HZ, ground, nlnm, nhnm)
        ],
        "tilt_coupling": {"convention": "x_meas = x + T theta, T(s) = -g/s^2 (+g/omega^2 on j omega)",
                          "regularised": f"T(s) = -g/((s + eps)(s + 2 eps)), eps = 2 pi {cfg.fit.tilt_eps_hz:g} Hz"},
    }
    # xi of the physical noise (lambda_x is a design weight, not ground motion), of the design plant's kind
    out["xi_band_rms"] = {loop: band_rms_of(lambda f, lp=loop: models.xi(lp, f, weighted=False), XI_BANDS)
                          for loop in ("x", "theta")}
    out["xi_band_rms_units"] = {"x": "m", "theta": "rad"}
    out["xi_kind"] = "coupled ISI" if models.coupled else "diagonal ISI (the paper's)"
    f_fit = np.logspace(np.log10(lo), np.log10(hi), 81)
    out["ground_asd"] = {"freq_hz": f_fit.tolist(), "x_m": models.ground("x", f_fit).tolist(),
                         "theta_rad": models.ground("theta", f_fit).tolist(),
                         "units": {"x_m": "m/sqrt(Hz)", "theta_rad": "rad/sqrt(Hz)"},
                         "model": models.ground_model.label}
    if models.reference_mass is not None:
        rm = models.reference_mass
        out["reference_mass"] = {"pendulum_hz": rm.pendulum_hz, "tilt_hz": rm.tilt_hz, "p_r_m": rm.p_r,
                                 "c_ls1_m": rm.c_ls1,
                                 "thermal_torque_at_0.1Hz_Nm_rtHz": float(rm.thermal_torque_asd([0.1])[0])}
    return out
