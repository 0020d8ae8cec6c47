"""The node graph as one linear sampled system: what the platform should do, given the noise models.

Every node of the graph is linear at the samples: the ZOH platform, the
HoQI (x - x_g + n), the inertial sensors (x + T theta + n, T by Tustin),
the controller's second-order sections and its one-sample command delay.
Stacking them gives the transfer from each noise source

    [x_g, theta_g, hoqi_x, hoqi_theta, inertial_x, inertial_theta]

to the platform's [x, theta] at z = e^{j w T}, and with the sources' model
ASDs the predicted ASD of the platform motion; the sources are independent,
so their powers add.  The ground enters the HoQI and the platform as the same
signal, so the displacement sensor's ground noise and the platform's ground
disturbance are correlated here (the generalized plant treats them as
independent sources).

Examples
--------
>>> import numpy as np
>>> from offline_opt.models.configuration import load_configuration
>>> unity = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])     # all filters zero: open loop
>>> sim = SampledGraph(load_configuration("omnisens"), {n: unity for n in ("H_theta", "K_theta", "H_x", "K_x")}, 1024.0)
>>> H = sim.response([0.01])   # (2 outputs, 6 sources, 1 frequency)
>>> bool(abs(abs(H[0, 0, 0]) - 1.0) < 1e-3)    # the platform follows the ground below its modes
True
"""
from __future__ import annotations

import numpy as np
import scipy.signal

from offline_opt.models.configuration import Configuration
from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.sources import SOURCES, source_asds
from offline_opt.models.tilt import tilt_coupling_sos
from offline_opt.runtime.filter_file import Structure

from .discretise import zoh_platform_matrices
from .genplant import actuation_matrix




def design_structure(cfg: Configuration, fs: float) -> Structure:
    """The controller's structure a configuration designs for: the actuation matrix and, with
    synthesis.tilt_subtraction, the tilt coupling's sections at fs (what filters.json carries)."""
    tilt = tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, fs) if cfg.synthesis.tilt_subtraction else None
    return Structure(tuple(map(tuple, actuation_matrix(cfg).tolist())), tilt)


class SampledGraph:
    """The closed loop of the graph at fs, from the configuration and the filters' SOS (as loaded by the node).

    ``structure``: the controller's actuation matrix and tilt subtraction (default: the configuration's, as
    :func:`design_structure` gives it; an analysis passes the filter file's own).
    """

    def __init__(self, cfg: Configuration, sos: dict, fs: float, structure: Structure | None = None):
        self.cfg, self.fs = cfg, float(fs)
        self.Ap, self.Bp, self.Cp = zoh_platform_matrices(cfg.isi, fs)
        self.tilt_sos = tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, fs)
        self.sos = {name: np.asarray(s, float) for name, s in sos.items()}
        self.structure = design_structure(cfg, fs) if structure is None else structure
        self.models = NoiseModels(cfg)

    def _freqz(self, sos, f):
        return scipy.signal.sosfreqz(sos, worN=f, fs=self.fs)[1]

    def response(self, f_hz) -> np.ndarray:
        """H[output, source, frequency]: platform [x, theta] per unit of each source, at z = e^{j 2 pi f / fs}."""
        f = np.atleast_1d(np.asarray(f_hz, float))
        z = np.exp(2j * np.pi * f / self.fs)
        n = self.Ap.shape[0]
        # Platform: y = G (B_g g + B_u u z^-1), G = C (zI - A)^-1; u = [F, tau] = -[u4, u2].
        R = np.linalg.solve(z[:, None, None] * np.eye(n) - self.Ap, np.broadcast_to(self.Bp, (f.size,) + self.Bp.shape))
        G = self.Cp @ R  # (nf, 2, 4)
        Gg, Gu = G[:, :, :2], G[:, :, 2:] / z[:, None, None]
        M = np.asarray(self.structure.actuation, float)
        if not np.array_equal(M, np.eye(2)):
            Gu = Gu @ M  # [F, tau] = -M [u4, u2]
        Ht, Kt, Hx, Kx = (self._freqz(self.sos[k], f) for k in ("H_theta", "K_theta", "H_x", "K_x"))
        Tz = self._freqz(self.tilt_sos, f)
        # The controller on its inputs: u4 = Kx ((1 - Hx) x_disp + Hx x_inertial), u2 likewise; u = -(My y + Mn n)
        # with y the platform's [x, theta] and n the sources (offline_opt.models.sources).  With tilt
        # subtraction x_inertial enters as x_inertial - Ts theta_inertial (Ts the controller's own T).
        zero = np.zeros(f.size, complex)
        Ts = self._freqz(self.structure.tilt_sos, f) if self.structure.tilt_sos is not None else None
        controller = {"x_disp": (Kx * (1 - Hx), zero), "theta_disp": (zero, Kt * (1 - Ht)),
                      "x_inertial": (Kx * Hx, zero),
                      "theta_inertial": (zero if Ts is None else -Kx * Hx * Ts, Kt * Ht)}
        tilt_seen = Tz if Ts is None else Tz - Ts  # what of the platform's tilt reaches the x blend
        My = np.stack([np.stack([Kx, Kx * Hx * tilt_seen], -1), np.stack([zero, Kt], -1)], -2)
        Mn = np.zeros((f.size, 2, len(SOURCES)), complex)
        Sg = np.zeros((2, len(SOURCES)))
        for j, src in enumerate(SOURCES):
            for channel, sign in src.sensors:
                for row in range(2):
                    Mn[:, row, j] += controller[channel][row] if sign > 0 else -controller[channel][row]
            if src.platform_input is not None:
                Sg[src.platform_input, j] = 1.0
        # y = Gg Sg n - Gu (My y + Mn n)  =>  (I + Gu My) y = (Gg Sg - Gu Mn) n
        H = np.linalg.solve(np.eye(2) + Gu @ My, Gg @ Sg - Gu @ Mn)  # (nf, 2, sources)
        return np.moveaxis(H, 0, -1)

    def source_asd(self, f_hz) -> np.ndarray:
        """ASD of each source (SI/sqrt(Hz)) as the graph's nodes generate it: (len(SOURCES), nf)."""
        return source_asds(self.models, f_hz)

    def source_psd(self, f_hz) -> np.ndarray:
        """Each source's share of the platform's [x, theta] PSD (m^2/Hz, rad^2/Hz): (2, len(SOURCES), nf).

        The sources are independent, so their shares add in power to :meth:`platform_psd` (a noise
        budget, as pygwinc draws one).
        """
        H = self.response(f_hz)
        S = self.source_asd(f_hz) ** 2
        return np.abs(H) ** 2 * S[None, :, :]

    def platform_psd(self, f_hz) -> np.ndarray:
        """Predicted one-sided PSD of the platform's [x, theta] (m^2/Hz, rad^2/Hz): (2, nf)."""
        return self.source_psd(f_hz).sum(axis=1)

    def open_loop_psd(self, f_hz) -> np.ndarray:
        """The platform without control, same ground: (2, nf)."""
        f = np.atleast_1d(np.asarray(f_hz, float))
        z = np.exp(2j * np.pi * f / self.fs)
        n = self.Ap.shape[0]
        B = np.broadcast_to(self.Bp[:, :2], (f.size, n, 2))
        Gg = self.Cp @ np.linalg.solve(z[:, None, None] * np.eye(n) - self.Ap, B)
        ground = sorted((s.platform_input, j) for j, s in enumerate(SOURCES) if s.platform_input is not None)
        S = self.source_asd(f)[[j for _, j in ground]] ** 2
        return np.einsum("fos,sf->of", np.abs(Gg) ** 2, S)



def sos_to_ss(sos):
    """(A, B, C, D) of second-order sections in series, section by section (a single polynomial loses
    the slow poles, which crowd near z = 1)."""
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 1.0
    for row in np.asarray(sos, float):
        a, b, c, d = scipy.signal.tf2ss(row[:3], row[3:])
        a, b, c, d = np.atleast_2d(a), np.atleast_2d(b).reshape(-1, 1), np.atleast_2d(c).reshape(1, -1), float(np.squeeze(d))
        n, m = A.shape[0], a.shape[0]
        # series: this section after the previous ones (input of the section = output of the cascade so far)
        A = np.block([[A, np.zeros((n, m))], [b @ C, a]])
        B = np.vstack([B, b * D])
        C = np.hstack([d * C, c])
        D = d * D
    return A, B, C, D


def sampled_graph_poles(cfg: Configuration, sos: dict, fs: float, gain: float = 1.0,
                        structure: Structure | None = None) -> np.ndarray:
    """Poles of the graph's closed loop, noise off: the coupled ISI (cross terms included), ZOH, the sensors'
    tilt coupling, the filters' sections as the controller runs them, one sample of command delay.

    The design and its continuous and loop-by-loop sampled checks use the diagonal of the ISI, as the
    paper does.  On the coupled platform a force also tilts it, the tilt reaches the horizontal sensor
    through T, and a loop closes that the design never saw: this is the check that it is held too.
    ``gain`` scales the commands as the controller's engagement ramp does (0 to 1 over ramp_s);
    ``structure`` as for :class:`SampledGraph` (with tilt subtraction the platform's tilt cancels in the x
    blend: the sensor's T and the controller's are the same sections).
    """
    g = SampledGraph(cfg, sos, fs, structure)
    Ap, Bp, Cp = g.Ap, g.Bp, g.Cp
    F = {k: sos_to_ss(v) for k, v in g.sos.items()}
    At, Bt, Ct, Dt = sos_to_ss(g.tilt_sos)
    sizes = [4, At.shape[0]] + [F[k][0].shape[0] for k in ("H_theta", "K_theta", "H_x", "K_x")] + [2]
    off = np.cumsum([0] + sizes)
    n = int(off[-1])
    S, T, HT, KT, HX, KX, D = (slice(int(off[i]), int(off[i + 1])) for i in range(7))
    cx, ct = Cp[0:1], Cp[1:2]
    A = np.zeros((n, n))
    A[S, S] = Ap  # s+ = Ap s + Bu d, d = [F, tau] applied this sample
    A[S, D] = Bp[:, 2:]
    A[T, S] = Bt @ ct  # tilt coupling inside the horizontal sensor: t+ = At t + Bt theta
    A[T, T] = At
    y3 = np.zeros((1, n))  # x_in - x_disp with the noise off: the tilt coupling's output
    if g.structure.tilt_sos is None:
        y3[:, S] = Dt * ct
        y3[:, T] = Ct
    a, _b, c, _d = F["H_theta"]
    A[HT, HT] = a  # H_theta sees noise only (y1 = 0 here)
    y2 = np.zeros((1, n))
    y2[:, HT] = c
    y2[:, S] += ct
    def through(name, sl, y):
        """Wire filter ``name`` (states ``sl``) to the input row ``y``; its output row."""
        a, b, c, d = F[name]
        A[sl] += b @ y
        A[sl, sl] += a
        u = d * y
        u[:, sl] += c
        return u

    u2 = through("K_theta", KT, y2)
    u3 = through("H_x", HX, y3)
    y4 = u3.copy()
    y4[:, S] += cx
    u4 = through("K_x", KX, y4)
    M = np.asarray(g.structure.actuation, float)
    A[D] = -gain * (M @ np.vstack([u4, u2]) if not np.array_equal(M, np.eye(2)) else np.vstack([u4, u2]))  # d+ = -gain M [u4, u2]
    return np.linalg.eigvals(A)
