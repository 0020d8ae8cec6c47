"""Figures for ``etiso models --plot``.  matplotlib is imported only here, and lazily."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import save_figure_atomic

NM = 1e9


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - matplotlib is a core dependency
        raise ImportError("plotting needs matplotlib: pip install matplotlib") from exc
    return plt


def _style(ax, ylabel: str) -> None:
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def _save(plt, fig, path: Path, overwrite: bool, dpi: int = 110, tight: bool = True) -> Path:
    """Write ``fig`` to ``path`` (atomically) and close it; ``tight=False`` keeps the figure's own margins (a
    tight layout draws the whole figure once more to measure it: half of a budget plot's time)."""
    if tight:
        fig.tight_layout()
    save_figure_atomic(fig, path, overwrite=overwrite, dpi=dpi)
    plt.close(fig)
    return path


def plot_xi_decomposition(gp, models, path: Path, overwrite: bool = False) -> Path:
    """The paper's Figs. 3-4: eta_dist, eta_disp, eta_sens and xi of both loops, model and fits.

    Dashed: the fit of P's block of the same name where P has one (the coupled plant colours the ground and
    the displacement sensors' readout as sources of their own, not as eta_dist and eta_disp)."""
    plt = _pyplot()
    lo, hi = gp.config.fit.band_hz
    f = np.logspace(np.log10(lo) - 0.5, np.log10(hi) + 0.3, 500)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    units = {"theta": "rad/√Hz", "x": "m/√Hz"}
    styles = {"dist": ("C0", r"$\eta_{dist}$"), "disp": ("C1", r"$\eta_{disp}$"), "sens": ("C2", r"$\eta_{sens}$")}
    for ax, loop in zip(axes, ("theta", "x")):
        for src, (color, label) in styles.items():
            ax.loglog(f, models.asd(loop, src, f), color=color, label=label)
            block = gp.blocks.get(f"eta_{loop}_{src}")
            if block is not None:
                ax.loglog(f, np.abs(block.freqresp(f)[0, 0]) / NM, color=color, ls="--", lw=0.8)
        ax.loglog(f, models.xi(loop, f), color="k", lw=2, label=r"$\xi$")
        # W acts on acceleration (1/(omega^2 xi)); shown back in displacement units.
        w_acc = np.abs(gp.fits[f"W_{loop}"].response(f))
        ax.loglog(f, 1 / (NM * w_acc * (2 * np.pi * f) ** 2), color="k", ls="--", lw=0.8,
                  label=r"$1/W_p$ fit (dashed: fits)")
        ax.axvspan(lo, hi, color="0.95", zorder=0)
        ax.set_title(f"{gp.config.name}: {'θ' if loop == 'theta' else 'x'} loop")
        _style(ax, f"ASD [{units[loop]}]")
    return _save(plt, fig, path, overwrite)


def plot_fits(gp, path: Path, overwrite: bool = False) -> Path:
    """Every fitted colouring filter and weight against its data, with the error in dB."""
    plt = _pyplot()
    names = list(gp.fits)
    cols = 4
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(2 * rows, cols, figsize=(4 * cols, 4.2 * rows), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 1] * rows})
    for k, name in enumerate(names):
        fit = gp.fits[name]
        r, c = divmod(k, cols)
        ax, ax_err = axes[2 * r, c], axes[2 * r + 1, c]
        resp = np.abs(fit.response(fit.f_hz))
        ax.loglog(fit.f_hz, fit.target, "k.", ms=2, label="data")
        ax.loglog(fit.f_hz, resp, "C3", label=f"fit, order {fit.order}")
        ax.set_title(f"{name}: worst {fit.worst_db:.2f} dB", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        ax_err.semilogx(fit.f_hz, 20 * np.log10(resp / fit.target), "C3")
        ax_err.axhline(1.0, color="0.5", ls=":")
        ax_err.axhline(-1.0, color="0.5", ls=":")
        ax_err.set_ylabel("dB", fontsize=8)
        ax_err.set_xlabel("frequency [Hz]", fontsize=8)
    for k in range(len(names), rows * cols):
        r, c = divmod(k, cols)
        axes[2 * r, c].axis("off")
        axes[2 * r + 1, c].axis("off")
    fig.suptitle(f"{gp.config.name}: colouring filters (nm, nrad) and acceleration weights (1/(nm/s²), 1/(nrad/s²))")
    return _save(plt, fig, path, overwrite, dpi=100)


def plot_ground(models, path: Path, overwrite: bool = False, measured=None) -> Path:
    """Ground model against Peterson's NLNM/NHNM (and a measured percentile ASD if given)."""
    from offline_opt.models.ground import peterson_displacement_asd

    plt = _pyplot()
    f = np.logspace(-3, 2, 400)
    nlnm, nhnm = peterson_displacement_asd(f)
    fig, ax = plt.subplots(figsize=(7, 4.8))
    ax.loglog(f, models.ground("x", f), "C0", lw=2, label="ground model x_g [m/√Hz]")
    ax.loglog(f, models.ground("theta", f), "C1", lw=2, label="ground tilt θ_g [rad/√Hz]")
    ax.loglog(f, nlnm, "k--", label="NLNM (obspy)")
    ax.loglog(f, nhnm, "k:", label="NHNM (obspy)")
    if measured is not None:
        ax.loglog(measured.freq_hz, measured.displacement_asd, "C2", label=f"{measured.trace_id} p{measured.percentile:g}")
    _style(ax, "ASD")
    return _save(plt, fig, path, overwrite)


def plot_design(gp, filters_scaled, path: Path, overwrite: bool = False, title: str = "") -> Path:
    """The paper's Appendix D: H and 1 - H of both blends, and the open-loop gains K p of both loops
    (magnitude and phase), with the unity-gain line.  ``filters_scaled`` in P's units, contract order."""
    plt = _pyplot()
    f = np.logspace(-3, 2.7, 1200)
    resp = [k.freqresp(f)[0, 0] for k in filters_scaled]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for (i, loop), color in zip(((0, "theta"), (2, "x")), ("C0", "C1")):
        axes[0].loglog(f, np.abs(resp[i]), color=color, label=f"H_{loop} (inertial)")
        axes[0].loglog(f, np.abs(1 - resp[i]), color=color, ls="--", label=f"1 - H_{loop} (displacement)")
    for (k, p_name, loop), color in zip(((1, "p_theta", "theta"), (3, "p_x", "x")), ("C0", "C1")):
        L = resp[k] * gp.blocks[p_name].freqresp(f)[0, 0, :]
        axes[1].loglog(f, np.abs(L), color=color, label=f"|K_{loop} p_{loop}|")
        axes[2].semilogx(f, np.degrees(np.unwrap(np.angle(L))), color=color, label=f"K_{loop} p_{loop}")
    axes[1].axhline(1.0, color="k", lw=0.6)
    axes[2].axhline(-180.0, color="k", lw=0.6)
    _style(axes[0], "blend magnitude")
    _style(axes[1], "open-loop gain")
    _style(axes[2], "open-loop phase [deg]")
    if title:
        fig.suptitle(title)
    return _save(plt, fig, path, overwrite)


def plot_siso_mimo(name: str, f, curves: dict, open_loop, xi: dict, path: Path, overwrite: bool = False) -> Path:
    """The paper's Fig. 8 and its x counterpart: the theta residual (left) and the platform x (right) of the
    SISO and the MIMO design, with the open loop and xi.  ``curves[design]``: ASDs [x, theta], SI."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, row, loop, unit in ((axes[0], 1, "theta", "rad"), (axes[1], 0, "x", "m")):
        for (design, asd), color in zip(curves.items(), ("C3", "C0")):
            ax.loglog(f, asd[row], color=color, label=f"{design}")
        ax.loglog(f, open_loop[row], color="0.5", lw=0.8, label="open loop")
        ax.loglog(f, xi[loop], color="k", ls=":", label=f"xi_{loop} (acausal optimum)")
        _style(ax, f"{loop} ASD [{unit}/rtHz]")
    axes[0].set_title(f"{name}: theta residual, SISO against MIMO")
    axes[1].set_title(f"{name}: what each theta loop leaves in x")
    return _save(plt, fig, path, overwrite)
