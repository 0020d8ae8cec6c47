"""The design problem: H2 on z2 subject to H-infinity on z1 and closed-loop stability.

:class:`DesignProblem` holds the generalized plant, the four tunable filters
in the contract order [H_theta, K_theta, H_x, K_x], and two ways to score a
parameter vector:

* on a frequency grid, from P(j w) computed once (fast, used by the
  optimiser), with analytic gradients: for u = K y,
  T = P11 + P12 K (I - P22 K)^-1 P21 and dT/dK_i = (P12 N e_i)(e_i^T M P21),
  M = (I - P22 K)^-1, N = (I - K P22)^-1;
* exactly (:meth:`DesignProblem.exact`, the figures we report): the H2 norm from a Lyapunov equation
  when its two expressions agree to 1e-6, else (most designs here) the quadrature of P's accurate
  block-by-block response on a grid refined around the closed loop's lightly damped poles; the
  H-infinity norm as the accurate response's peak, AB13DD's (Bruinsma-Steinbuch) frequency checked on it;
  the spectral abscissa from each loop's eigenvalues.

Grid H2: ||T||_2^2 = (1/pi) int_0^inf ||T(jw)||_F^2 dw = 2 int_0^inf ||T||_F^2 df,
integrated by the trapezoid rule in ln f.

"""
from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from offline_opt.plant.genplant import GeneralizedPlant, closed_loop_lft, lft_matrices
from offline_opt.statespace import balanced_gramians, structural_subsystem
from .tunable import TunableFilter

FILTER_NAMES = ("H_theta", "K_theta", "H_x", "K_x")
N_U = 4
H_THETA, K_THETA, H_X, K_X = range(4)  #: positions of the filters in the contract order


@dataclasses.dataclass(frozen=True, kw_only=True)
class Constraints:
    """What a design must hold besides the H-infinity bound on z1: the configuration's synthesis section.

    ``Constraints.of(cfg.synthesis)`` takes them from a configuration; a study changes one with
    ``dataclasses.replace``.
    """

    stability_margin: float = 1.0e-4  #: every loop pole p has Re p < -margin (rad/s)
    min_damping: float = 0.0  #: and Re p + min_damping |Im p| < -margin (a damping cone)
    max_sensitivity: float = 0.0  #: |1 / (1 + K p)| <= this on the design grid, each loop (0: no bound)
    #: the damping cone of the loop the ISI's cross terms close (at least min_damping): the paper's SISO
    #: loops never see its poles, and a stable but lightly damped one is a resonance of the real platform
    #: that no H2 cost on a diagonal P counts
    coupled_min_damping: float = 0.0
    #: the paper's finite-UGF rule: in every 1/3-octave band from hf_from_hz up to hf_to_hz, the closed loop's
    #: platform motion (x and theta) at most this times the open loop's, in band RMS (0: no bound)
    hf_ratio: float = 0.0
    hf_from_hz: float = 10.0
    hf_to_hz: float = 512.0  #: the node's Nyquist frequency (``of(..., fs=)``)
    #: the same rule below the design band (0: off): where the cost does not look, a loop may still drive the
    #: platform far from where the ground holds it (a tilt sensor's noise through g / omega^2)
    lf_ratio: float = 0.0
    lf_from_hz: float = 1.0e-3
    lf_to_hz: float = 1.0e-2

    @classmethod
    def of(cls, synthesis, fs: float | None = None) -> "Constraints":
        """From a configuration's synthesis section; ``fs``, the node rate, sets the top of the high-frequency bands."""
        extra = {} if fs is None else {"hf_to_hz": fs / 2}
        return cls(stability_margin=synthesis.stability_margin, min_damping=synthesis.min_damping,
                   max_sensitivity=synthesis.max_sensitivity, coupled_min_damping=synthesis.coupled_min_damping,
                   hf_ratio=synthesis.high_frequency_ratio, hf_from_hz=synthesis.high_frequency_from_hz,
                   lf_ratio=synthesis.low_frequency_ratio, lf_from_hz=synthesis.low_frequency_from_hz,
                   lf_to_hz=synthesis.low_frequency_to_hz, **extra)

    def rule(self, rule: str) -> tuple[float, float, float]:
        """(bound, from Hz, to Hz) of the high-frequency ("hf") or the low-frequency ("lf") rule."""
        if rule == "hf":
            return self.hf_ratio, self.hf_from_hz, self.hf_to_hz
        return self.lf_ratio, self.lf_from_hz, self.lf_to_hz

    def rule_bands(self, rule: str) -> list[tuple[float, float]]:
        """The 1/3-octave bands of the rule (Hz)."""
        return third_octave_bands(*self.rule(rule)[1:])


def third_octave_bands(f_lo: float, f_hi: float) -> list[tuple[float, float]]:
    """Contiguous 1/3-octave bands f_lo 2^(k/3) .. f_lo 2^((k+1)/3) that lie within [f_lo, f_hi] (Hz).

    >>> [tuple(round(float(e), 2) for e in b) for b in third_octave_bands(10.0, 20.0)]
    [(10.0, 12.6), (12.6, 15.87), (15.87, 20.0)]
    """
    n = int(np.floor(3 * np.log2(f_hi / f_lo) + 1e-9))
    edges = f_lo * 2.0 ** (np.arange(n + 1) / 3)
    return list(zip(edges[:-1], edges[1:]))


@dataclasses.dataclass(frozen=True)
class Loop:
    """A loop whose poles the stability constraint holds: which filters move them, and the plant it closes."""

    name: str
    filters: tuple  #: indices (contract order) of the filters whose parameters move its poles
    plant: str | None  #: the SISO plant block K closes (None: the coupled loop, see coupled_loop_matrix)


#: The paper's SISO loops K_theta p_theta and K_x p_x, and the loop the ISI's cross terms close through
#: K_theta, T, H_x and K_x (H_theta sees noise only and stays out of every loop).
SISO_LOOPS = (Loop("theta", (K_THETA,), "p_theta"), Loop("x", (K_X,), "p_x"))
COUPLED_LOOP = Loop("coupled", (K_THETA, H_X, K_X), None)
#: with tilt subtraction the platform's tilt no longer reaches the x blend: H_x sees noise only
COUPLED_LOOP_TILT_SUBTRACTED = Loop("coupled", (K_THETA, K_X), None)


@dataclasses.dataclass
class Scores:
    h2_sq: float  #: ||T_w->z2||_2^2
    z1_peak: float  #: max over the grid (or exact) of ||T_w->z1(jw)||
    abscissa: float  #: largest real part of the closed-loop poles (rad/s)
    z1_peak_hz: float = float("nan")  #: where the exact peak is
    h2_method: str = ""  #: how h2_sq was obtained: "lyapunov", "quadrature" or "quadrature-refined"


class DesignProblem:
    """Filters, plant and grid for one configuration."""

    def __init__(self, gp: GeneralizedPlant, filters: list[TunableFilter], gamma: float,
                 f_grid: np.ndarray | None = None, constraints: Constraints = Constraints(),
                 coupled: bool = True, objective_output: int = 1, fixed: tuple = ()):
        """``constraints``: margins, damping cones and the sensitivity bound (:class:`Constraints`).
        ``objective_output``: 1 minimises the H2 norm of z2 (the paper's design), 0 that of z1 (a
        theta loop designed on its own: the SISO comparison).  ``fixed``: indices of filters whose
        parameters are held at their current values (bounds lb = ub)."""
        if [f.kind for f in filters] != ["H", "K", "H", "K"]:
            raise ValueError("filters must be [H_theta, K_theta, H_x, K_x]")
        self.gp = gp
        self.filters = filters
        self.objective_output = int(objective_output)
        self.fixed = tuple(fixed)
        self.gamma = float(gamma)
        self.constraints = constraints
        self.margin = constraints.stability_margin
        self.min_damping = float(constraints.min_damping)
        self.f = np.logspace(-3, 3, 301) if f_grid is None else np.asarray(f_grid, float)
        self.Pf = _grid_response(gp, self.f)  # (nf, 6, 10)
        lnf = np.log(self.f)
        dl = np.diff(lnf)
        w = np.zeros(self.f.size)
        w[:-1] += dl / 2
        w[1:] += dl / 2
        self.quad_w = 2 * self.f * w  # int g df = int g f dlnf
        sizes = [flt.n_params for flt in filters]
        self.slices = [slice(a, b) for a, b in zip(np.cumsum([0] + sizes[:-1]), np.cumsum(sizes))]
        self.n_params = int(sum(sizes))
        self._P = gp.ss
        self._cascade = "p_theta" in getattr(gp, "blocks", {})
        #: also hold the loop the ISI's cross terms close (:meth:`coupled_matrix`)
        self.coupled = bool(coupled and "p_coupled" in getattr(gp, "blocks", {}))
        self.tilt_subtraction = bool(getattr(getattr(getattr(gp, "config", None), "synthesis", None),
                                             "tilt_subtraction", False))
        self.coupled_loop = COUPLED_LOOP_TILT_SUBTRACTED if self.tilt_subtraction else COUPLED_LOOP
        self.loops = SISO_LOOPS + ((self.coupled_loop,) if self.coupled else ())
        # Its slowest poles sit at the zeros of H_x and at T's regularisation (tilt_eps_hz, not physics:
        # one is at H_x's zero at the origin whatever the filters); the constraint holds the poles above
        # ten times the regularisation's frequency.
        cfg = getattr(gp, "config", None)
        eps_hz = cfg.fit.tilt_eps_hz if cfg is not None else 1.0e-4
        self.coupled_floor = 2 * np.pi * 10 * eps_hz  #: rad/s
        self.max_sensitivity = float(constraints.max_sensitivity)
        self.coupled_min_damping = max(self.min_damping, float(constraints.coupled_min_damping))
        self._p_grid = None
        self.hf_ratio = float(constraints.hf_ratio)
        self.lf_ratio = float(constraints.lf_ratio)
        self._hf_bands = None
        self._lf_grid = None

    # -- the high- and low-frequency rules -----------------------------------------------------------------
    def hf_band_matrix(self) -> np.ndarray:
        """(bands, nf): row b holds the H2 quadrature weights of the grid frequencies in 1/3-octave band b of the
        high-frequency rule (each grid point in one band, by its own frequency), rebuilt when the grid grows."""
        if self._hf_bands is None or self._hf_bands.shape[1] != self.f.size:
            # the design grid's points; the H-infinity refinement's (zero weight) do not count
            w = np.where(self.quad_w > 0, self.quad_w, 0.0)
            self._hf_bands = np.array([np.where((self.f >= lo) & (self.f < hi), w, 0.0)
                                       for lo, hi in self.constraints.rule_bands("hf")])
        return self._hf_bands

    def rule_grid(self, rule: str) -> tuple:
        """(f, P, B) of a rule: its frequencies, P's response there (nf, 6, 10) and its bands' quadrature
        weights (bands, nf).  The high-frequency rule's are the design grid's own.

        The low-frequency rule's are the design grid's points in its bands, with P's x ground as the
        platform gets it.  P's x ground carries lambda_x, the paper's boost of the ground below 0.05 Hz (10x at
        DC), which is a weight of the cost, not the ground: against it a loop 10x above the platform's own
        open loop passed the rule (BRS-T360, 1-10 mHz).  So the rule's P has the g_x fit alone."""
        if rule == "hf":
            return self.f, self.Pf, self.hf_band_matrix()
        if self._lf_grid is None:  # the refinement's points (zero weight) never fall in it: made once
            bands = self.constraints.rule_bands("lf")
            take = (self.quad_w > 0) & (self.f >= bands[0][0]) & (self.f < bands[-1][1])
            f = self.f[take]
            B = np.array([np.where((f >= lo) & (f < hi), self.quad_w[take], 0.0) for lo, hi in bands])
            P = self.gp.signal_response(f, self.gp.outputs, {"ground_x": self.gp.fits["g_x"].response(f)})
            self._lf_grid = (f, np.moveaxis(P, -1, 0), B)
        return self._lf_grid

    def rule_ratios(self, theta, rule: str = "hf") -> np.ndarray:
        """(bands, 2): closed over open loop, band RMS, of z1 (theta) and z2 (x) in each band of the rule."""
        f, P, B = self.rule_grid(rule)
        return np.sqrt((B @ self._closed_loop_power(theta, f, P)) / (B @ _open_power(P)))

    def rule_constraint(self, theta, rule: str = "hf"):
        """(g, dg): g = ln(bound^2 P_open) - ln(P_closed) >= 0 per band of the rule, theta's bands then x's."""
        f, P, B = self.rule_grid(rule)
        bound = self.constraints.rule(rule)[0]
        pw, dpw = self.grid_power_jacobian(theta, f, P)
        ol = B @ _open_power(P)
        g, dg = [], []
        for r in (0, 1):
            cl = B @ pw[:, r]
            g.append(np.log(bound**2 * ol[:, r]) - np.log(cl))
            dg.append(-(B @ dpw[r]) / cl[:, None])
        return np.concatenate(g), np.vstack(dg)

    def grid_power_jacobian(self, theta, f: np.ndarray | None = None, P: np.ndarray | None = None):
        """|T_z|^2 on the grid (or on ``f``, with P's response ``P`` there), (nf, 2), and its Jacobian for z1 and
        z2, each (nf, n_params)."""
        f, P = (self.f, self.Pf) if f is None else (f, P)
        nf = f.size
        Kv, dK = self._filter_responses(theta, f)
        T, a, b = closed_loop_lft(P, Kv, parts=True)  # a = P12 N: column i is a_i; b = M P21: row i is b_i
        pw = np.sum(np.abs(T) ** 2, axis=2)
        dpw = [np.zeros((nf, self.n_params)), np.zeros((nf, self.n_params))]
        for i, sl in enumerate(self.slices):
            g = a[:, :, i] * np.einsum("kj,krj->kr", b[:, i, :], np.conj(T))
            for r in (0, 1):
                dpw[r][:, sl] = 2 * np.real(g[:, r][:, None] * dK[i])
        return pw, dpw

    def _filter_responses(self, theta, f: np.ndarray | None = None):
        """Each filter's response on the grid (or on ``f``), (nf, 4) in the contract order, and its Jacobians
        (nf, n_params_i)."""
        f = self.f if f is None else f
        Kv = np.empty((f.size, N_U), complex)
        dK = []
        for i, (flt, th) in enumerate(zip(self.filters, self.split(theta))):
            r, J = flt.response_and_jac(th, f)
            Kv[:, i] = r
            dK.append(J)
        return Kv, dK

    def _lft_parts(self, Kv):
        """T on the grid, a = P12 N and b = M P21 (see :func:`closed_loop_lft`): the gradient's factors."""
        return closed_loop_lft(self.Pf, Kv, parts=True)

    # -- parameters ------------------------------------------------------------------------------
    def pack(self) -> np.ndarray:
        return np.concatenate([flt.params for flt in self.filters])

    def split(self, theta):
        return [theta[s] for s in self.slices]

    def bounds(self):
        out = []
        for i, flt in enumerate(self.filters):
            out += [(float(v), float(v)) for v in flt.params] if i in self.fixed else list(flt.bounds())
        return out

    # -- grid evaluation -------------------------------------------------------------------------
    def add_constraint_frequencies(self, f_hz) -> None:
        """Add frequencies to the H-infinity constraint only (zero H2 quadrature weight): peak refinement."""
        f_new = np.setdiff1d(np.asarray(f_hz, float), self.f)
        f_new = f_new[np.isfinite(f_new) & (f_new > 0)]
        if f_new.size == 0:
            return
        self.f = np.concatenate([self.f, f_new])
        self.Pf = np.concatenate([self.Pf, np.moveaxis(self.gp.freqresp(f_new), -1, 0)])
        self.quad_w = np.concatenate([self.quad_w, np.zeros(f_new.size)])

    def _closed_loop_power(self, theta, f: np.ndarray, P: np.ndarray) -> np.ndarray:
        """sum over the noise inputs of |T_w->z(j 2 pi f)|^2, (nf, 2), from P's response P (nf, 6, 10) on f."""
        Kv = np.stack([flt.response_and_jac(np.real(th), f)[0] for flt, th in zip(self.filters, self.split(theta))], 1)
        return np.sum(np.abs(closed_loop_lft(P, Kv)) ** 2, axis=2)

    def output_power(self, theta) -> np.ndarray:
        """|T_w->z(j w_k)|^2 summed over the noise inputs, shape (nf, 2): z1, z2 (the grid H2's integrand)."""
        return self._closed_loop_power(theta, self.f, self.Pf)

    def _power_on(self, theta, f: np.ndarray) -> np.ndarray:
        """The objective's |T|^2 on another grid f, from P's response there (computed once per plant and
        grid) and the filters': what :func:`h2_squared`'s quadrature integrates, without ~4000 LU solves of
        the whole closed loop (0.7 s a start)."""
        return self._closed_loop_power(theta, f, _grid_response(self.gp, f))[:, self.objective_output]

    def open_loop_power(self) -> np.ndarray:
        """The same with every filter at zero, (nf, 2)."""
        return _open_power(self.Pf)

    def grid(self, theta, grad: bool = True):
        """(J, dJ, c, dc): grid H2^2 of z2 (or z1: objective_output), and c_k = |T_z1(j w_k)|^2 / gamma^2 with Jacobian."""
        nf = self.f.size
        Kv, dK = self._filter_responses(theta)
        T, a, b = self._lft_parts(Kv)  # T (nf, 2, 6); a = P12 N: column i is a_i; b = M P21: row i is b_i
        pw = np.sum(np.abs(T) ** 2, axis=2)  # (nf, 2)
        o = self.objective_output
        Jv = float(np.sum(self.quad_w * pw[:, o]))
        c = pw[:, 0] / self.gamma**2
        if not grad:
            return Jv, None, c, None
        dJ = np.zeros(self.n_params)
        dc = np.zeros((nf, self.n_params))
        for i, sl in enumerate(self.slices):
            # d ||T_r||^2 / dK_i = 2 Re(conj(T_r) . a_ri b_i) dK_i
            g = a[:, :, i] * np.einsum("kj,krj->kr", b[:, i, :], np.conj(T))  # (nf, 2)
            dJ[sl] = 2 * np.real((self.quad_w * g[:, o]) @ dK[i])
            dc[:, sl] = 2 * np.real(g[:, 0][:, None] * dK[i]) / self.gamma**2
        return Jv, dJ, c, dc

    def _loop_plants(self):
        """p_theta and p_x on the grid, computed again only when the grid has grown (peak refinement)."""
        if self._p_grid is None or self._p_grid[0].size != self.f.size:
            self._p_grid = _loop_plant_response(self.gp, self.f)
        return self._p_grid

    def sensitivity(self, theta):
        """(g, dg): g = ln(S_max^2 |1 + K p|^2) >= 0 on every grid frequency, theta loop then x loop.

        |S| = 1 / |1 + K p| of each SISO loop (u = -K y on p, with any design delay), the log keeping
        a constraint that spans ten decades of loop gain well scaled for SLSQP.
        """
        nf = self.f.size
        g = np.empty(2 * nf)
        dg = np.zeros((2 * nf, self.n_params))
        for j, (loop, p) in enumerate(zip(SISO_LOOPS, self._loop_plants())):
            (k_index,) = loop.filters
            r, J = self.filters[k_index].response_and_jac(self.split(theta)[k_index], self.f)
            one_plus_L = 1.0 + r * p
            mag2 = np.abs(one_plus_L) ** 2
            g[j * nf:(j + 1) * nf] = np.log(self.max_sensitivity ** 2 * mag2)
            dg[j * nf:(j + 1) * nf, self.slices[k_index]] = (
                2 * np.real(np.conj(one_plus_L)[:, None] * p[:, None] * J) / mag2[:, None])
        return g, dg

    def sensitivity_peaks(self, theta) -> tuple[float, float]:
        """max |S| on the grid of the theta loop and of the x loop."""
        out = []
        for loop, p in zip(SISO_LOOPS, self._loop_plants()):
            (k_index,) = loop.filters
            r = self.filters[k_index].response_and_jac(self.split(theta)[k_index], self.f)[0]
            out.append(float(np.max(1.0 / np.abs(1.0 + r * p))))
        return out[0], out[1]

    # -- exact evaluation ------------------------------------------------------------------------
    def closed_loop(self, theta):
        """Closed-loop (A, B, C, D) from w to z (complex-step safe, not prescaled)."""
        P = self._P
        ks = [flt.ss(th) for flt, th in zip(self.filters, self.split(theta))]
        dtype = np.result_type(*[k.A.dtype for k in ks], float)
        nk = [k.nstates for k in ks]
        n = sum(nk)
        Ak = np.zeros((n, n), dtype)
        Bk = np.zeros((n, N_U), dtype)
        Ck = np.zeros((N_U, n), dtype)
        Dk = np.zeros((N_U, N_U), dtype)
        o = 0
        for i, k in enumerate(ks):
            Ak[o:o + nk[i], o:o + nk[i]] = k.A
            Bk[o:o + nk[i], i] = k.B[:, 0]
            Ck[i, o:o + nk[i]] = k.C[0]
            Dk[i, i] = k.D[0, 0]
            o += nk[i]
        return lft_matrices(P, Ak, Bk, Ck, Dk, N_U)

    def _scaled_closed_loop(self, theta):
        from offline_opt.statespace import StateSpace

        return StateSpace(*[np.real(m) for m in self.closed_loop(theta)]).prescaled()

    # -- stability ---------------------------------------------------------------------------------
    # P is a cascade: y1 and y3 carry no platform motion, so H_theta, H_x and the tilt coupling sit
    # outside every loop.  The closed loop's poles are those of the loops K_theta p_theta and K_x p_x
    # (small matrices with accurate eigenvalues), of the filters themselves (stable by their
    # parametrisation) and of P's fixed noise and weight filters.  The whole ~100-state closed loop's
    # eigenvalues are not accurate enough for a margin of 1e-4 rad/s: its slow poles scatter.
    def loop_matrix(self, theta, loop: int):
        """A of SISO loop ``loop`` (0: theta, 1: x): p (with any design delay) under u = -K y (complex-step safe)."""
        (k_index,) = SISO_LOOPS[loop].filters
        return self._loop_matrix_of(self.filters[k_index].ss(self.split(theta)[k_index]), loop)

    def _loop_matrix_of(self, k, loop: int):
        p = self.gp.blocks[SISO_LOOPS[loop].plant]
        Dk = k.D[0, 0]
        return np.block([[p.A - Dk * (p.B @ p.C), -p.B @ k.C], [k.B @ p.C, k.A]])

    def coupled_matrix(self, theta):
        """A of the loop on the coupled ISI, noise off (complex-step safe): :func:`coupled_loop_matrix`."""
        return self._coupled_matrix_of([flt.ss(th) for flt, th in zip(self.filters, self.split(theta))])

    def _coupled_matrix_of(self, ks):
        return coupled_loop_matrix(self.gp.blocks, ks[K_THETA], ks[H_X], ks[K_X], self.tilt_subtraction)

    def _matrix_of(self, ks, loop: Loop):
        """``loop``'s matrix from the filters' state spaces ``ks`` (contract order)."""
        if loop.plant is None:
            return self._coupled_matrix_of(ks)
        (k_index,) = loop.filters
        return self._loop_matrix_of(ks[k_index], SISO_LOOPS.index(loop))

    def loop_abscissae(self, theta) -> np.ndarray:
        """Each loop's damped abscissa max(Re p + zeta_min |Im p|) over its poles p (rad/s): [theta, x
        (, coupled)].

        With zeta_min > 0 a pole must also be damped (a cone about the negative
        real axis): a loop pole parked at the margin as a high-Q resonance has a
        peak narrower than any grid, which the grid's H-infinity bound cannot see.
        """
        return np.array([np.max(self._scored(np.linalg.eigvals(np.real(self._matrix(theta, loop))), loop))
                         for loop in self.loops])

    def _scored(self, ev, loop: Loop):
        """The damped real parts the constraint holds; on the coupled loop, only of poles above the floor."""
        d = self._damped(ev, loop)
        if loop.plant is None:
            d = np.where(np.abs(ev) >= self.coupled_floor, d, -np.inf)
        return d

    def _matrix(self, theta, loop: Loop):
        return self.coupled_matrix(theta) if loop.plant is None else self.loop_matrix(theta, SISO_LOOPS.index(loop))

    def _zeta(self, loop: Loop) -> float:
        return self.coupled_min_damping if loop.plant is None else self.min_damping

    def _damped(self, ev, loop: Loop):
        return ev.real + self._zeta(loop) * np.abs(ev.imag)

    def _parameters_of(self, loop: Loop) -> list[int]:
        """Indices into theta of the parameters that move ``loop``'s poles."""
        return [m for k in loop.filters for m in range(self.slices[k].start, self.slices[k].stop)]

    def abscissa(self, theta) -> float:
        """Largest real part of the closed loop's parameter-dependent poles (rad/s).

        For a plant without the cascade's blocks (a generic P), from the whole closed loop.
        """
        if not self._cascade:
            return self.full_abscissa(theta)
        return float(np.max(self.loop_abscissae(theta)))

    def full_abscissa(self, theta) -> float:
        """Largest real part of all the closed loop's poles, from the equilibrated ~100-state matrix."""
        return float(np.max(np.linalg.eigvals(self._scaled_closed_loop(theta).A).real))

    def loop_abscissae_and_jacobian(self, theta, h: float = 1e-30):
        """Each loop's spectral abscissa and its gradient (simple eigenvalue: d lambda = v^H dA u / v^H u)."""
        values = np.zeros(len(self.loops))
        jac = np.zeros((len(self.loops), theta.size))
        parts = self.split(theta)
        ks = [flt.ss(th) for flt, th in zip(self.filters, parts)]
        owner = {m: k for k, sl in enumerate(self.slices) for m in range(sl.start, sl.stop)}
        for i, loop in enumerate(self.loops):
            A = np.real(self._matrix_of(ks, loop))
            ev, vl, vr = scipy.linalg.eig(A, left=True, right=True)
            j = int(np.argmax(self._scored(ev, loop)))
            u, v = vr[:, j], vl[:, j]
            denom = np.conj(v) @ u
            values[i] = self._damped(ev[j], loop)
            sign = self._zeta(loop) * np.sign(ev[j].imag)
            for m in self._parameters_of(loop):
                # complex step in parameter m: only its filter's state space changes (the others are reused)
                k = owner[m]
                tc = parts[k].astype(complex)
                tc[m - self.slices[k].start] += 1j * h
                stepped = list(ks)
                stepped[k] = self.filters[k].ss(tc)
                dA = self._matrix_of(stepped, loop).imag / h
                dlam = np.conj(v) @ dA @ u / denom
                jac[i, m] = float(dlam.real + sign * dlam.imag)
        return values, jac

    def closed_loop_poles(self, theta) -> np.ndarray:
        """The parameter-dependent closed-loop poles (rad/s): each loop's (:attr:`loops`) and the filters' own.

        P is a cascade, so these and P's fixed blocks' poles are all the closed loop has; each comes from a
        small matrix whose eigenvalues are accurate (the whole ~100-state closed loop's are not).
        """
        th = np.real(theta)
        out = [np.linalg.eigvals(np.real(self._matrix(th, loop))) for loop in self.loops]
        out += [np.linalg.eigvals(np.real(flt.ss(t).A)) for flt, t in zip(self.filters, self.split(th)) if flt.ss(t).A.size]
        return np.concatenate(out)

    def scoring_grid(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(f, is_refined): :data:`QUADRATURE_HZ` with points added around every lightly damped closed-loop pole.

        A pole of damping zeta has a resonance of relative half-width zeta in f; 4000 points from 1 uHz to
        100 kHz are 0.6 % apart, so a pole at zeta = 0.002 fell between them and its peak (and its share of
        the H2 integral) was missed or overcounted by tens of per cent.  Around each pole with zeta < 0.05
        (and 1 uHz < f < 100 kHz) :func:`resonance_regions` puts 801 points, even in ln f, over +-100 half-widths.
        """
        return refined_grid(self.closed_loop_poles(theta))

    def exact(self, theta) -> Scores:
        """H2^2 of the objective's output and the H-infinity norm of z1, scored on the accurate response; abscissa.

        H2: the Lyapunov route when its two expressions agree, else the trapezoid rule in ln f on
        :meth:`scoring_grid` (P's response from its blocks' own zeros and poles, so no digits are lost to the
        closed loop's dynamic range).  H-infinity: the largest of AB13DD's level-set peak, checked on the
        accurate response at its frequency, and the accurate response's maximum on the scoring grid, refined
        around the largest sample.  AB13DD on the ~100-state closed loop returned peaks of 900 (30 times the
        true one) at 0.36 mHz, where the closed loop has a slow pole and the response is 0.2: whether it did
        depended on the BLAS kernels, and it threw out the best designs on some machines.
        """
        abscissa = self.abscissa(theta)
        if abscissa >= 0:
            return Scores(float("inf"), float("inf"), abscissa)
        cl = self._scaled_closed_loop(theta)
        f, refined = self.scoring_grid(theta)
        pw = np.empty((f.size, 2))
        # P on the fixed quadrature grid once per plant (cached); on the pole-dependent points each time
        base = self._closed_loop_power(theta, QUADRATURE_HZ, _grid_response(self.gp, QUADRATURE_HZ))
        pw[~refined] = base[np.isin(QUADRATURE_HZ, f[~refined])]
        if refined.any():
            pw[refined] = self._closed_loop_power(theta, f[refined], np.moveaxis(self.gp.freqresp(f[refined]), -1, 0))
        # The objective's norm on the part of the closed loop its output sees (structurally): another loop's
        # slow colouring poles are then no round-off in the Gramians.
        objective = structural_subsystem(cl, [self.objective_output])
        # rtol 1e-6: on these loops the two Lyapunov expressions can agree to 1e-4 and still move by 1e-4 with the
        # BLAS threads or kernels (seen: one thread against two); the quadrature of the accurate response does not
        h2_sq, method = h2_squared(objective, output=0, rtol=1e-6, power=lambda ff: pw[:, self.objective_output], f_hz=f)
        z1 = structural_subsystem(cl, [0])
        try:
            _, f_level = hinf_norm(z1.A, z1.B, z1.C, z1.D, with_frequency=True)
        except Exception:  # slycot's own arithmetic errors: the response alone decides
            f_level = float("nan")
        peak, f_peak = self._response_peak(theta, f, pw[:, 0], f_level)
        return Scores(h2_sq, peak, abscissa, f_peak, h2_method=method)

    def _response_peak(self, theta, f, pw_z1, f_hint: float) -> tuple[float, float]:
        """max |T_z1| on the accurate response: the grid's largest sample and AB13DD's frequency, each refined by a
        golden-section search over its neighbouring grid interval."""
        candidates = [int(np.argmax(pw_z1))]
        starts = [(f[max(candidates[0] - 1, 0)], f[min(candidates[0] + 1, f.size - 1)])]
        if np.isfinite(f_hint) and f_hint > 0:
            starts.append((f_hint * (1 - 1e-3), f_hint * (1 + 1e-3)))
        power = lambda ff: self._closed_loop_power(theta, np.atleast_1d(ff),
                                                   np.moveaxis(self.gp.freqresp(np.atleast_1d(ff)), -1, 0))[:, 0]
        best_p, best_f = float(pw_z1[candidates[0]]), float(f[candidates[0]])
        for lo, hi in starts:
            fm, pm = _golden_max(power, np.log(lo), np.log(hi))
            if pm > best_p:
                best_p, best_f = pm, fm
        return float(np.sqrt(best_p)), best_f


#: P's response on a grid, per plant object and grid: every start of a synthesis builds its problem on the same
#: plant and grid (a ~90-state response on ~900 frequencies, 0.1-0.3 s each time otherwise).
_RESPONSES: dict = {}


#: at most this many responses on other grids (a peak refinement's grown grid) are kept besides the pinned ones
_UNPINNED_MAX = 16


def _cached(kind: str, gp, f: np.ndarray, compute):
    """P's (or the loops') response on ``f``, computed once per plant and grid.  The design grid's and the
    quadrature grid's entries are pinned; the others (each peak refinement grows a start's grid) are evicted
    oldest first beyond :data:`_UNPINNED_MAX`, so a refinement never throws out the shared grids."""
    key = (kind, id(gp), f.size, hash(f.tobytes()))
    hit = _RESPONSES.get(key)
    if hit is None or hit[0] is not gp:  # the id of a plant that is gone may be reused
        pinned = f is QUADRATURE_HZ or _is_design_grid(f)
        unpinned = [k for k, v in _RESPONSES.items() if not v[2]]
        while len(unpinned) >= _UNPINNED_MAX:
            _RESPONSES.pop(unpinned.pop(0))
        hit = _RESPONSES[key] = (gp, compute(), pinned)
    return hit[1]


def _is_design_grid(f: np.ndarray) -> bool:
    g = _design_grid_cached()
    return f.size == g.size and np.array_equal(f, g)


_DESIGN_GRID = []


def _design_grid_cached() -> np.ndarray:
    if not _DESIGN_GRID:
        from .multistart import design_grid

        _DESIGN_GRID.append(design_grid())
    return _DESIGN_GRID[0]


def _open_power(P: np.ndarray) -> np.ndarray:
    """sum over the noise inputs of |P_w->z|^2, (nf, 2): the loops open."""
    return np.sum(np.abs(P[:, :2, :6]) ** 2, axis=2)


def _grid_response(gp, f: np.ndarray) -> np.ndarray:
    """P(j 2 pi f) as (nf, 6, 10), shared by the problems on one plant and grid (read only)."""
    return _cached("P", gp, f, lambda: _read_only(np.moveaxis(gp.freqresp(f), -1, 0)))


def _loop_plant_response(gp, f: np.ndarray) -> list:
    """p_theta and p_x on f, shared likewise."""
    return _cached("p", gp, f, lambda: [_read_only(gp.blocks[loop.plant].freqresp(f)[0, 0, :]) for loop in SISO_LOOPS])


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def si_filters(gp: GeneralizedPlant, filters) -> dict:
    """SI state-space of each filter: the optimiser's scaling undone (factor on C and D)."""
    out = {}
    for name, flt in zip(FILTER_NAMES, filters):
        raw = flt.ss().real()
        out[name] = raw.scaled(out_scale=gp.to_si[name])
    return out


def si_sos(gp: GeneralizedPlant, filters, fs: float) -> dict:
    """Each filter's second-order sections at fs, in SI, as the export writes them and the controller runs them."""
    from offline_opt.plant.discretise import tustin_sos

    return {name: tustin_sos(sys, fs) for name, sys in si_filters(gp, filters).items()}


def coupled_loop_matrix(blocks, k_theta, h_x, k_x, tilt_subtraction: bool = False):
    """A of the closed loop on the coupled ISI with the noise off, filters in P's units (complex-step safe).

    P's loops use the diagonal of the ISI's actuator response, as the paper's
    SISO loops do.  On the real platform the force also tilts it and the
    torque also moves it; the tilt reaches the horizontal sensor through T and
    its blend H_x, and a loop through K_x, K_theta, T and H_x closes that P
    never sees (it made a BRS-T360 design unstable in the node graph).  States:
    [p_coupled, T, K_theta, H_x, K_x]; H_theta only sees noise and stays out.
    ``blocks`` are the generalized plant's (``p_coupled``: inputs [u4, u2],
    outputs [x, theta]; ``T``).  With ``tilt_subtraction`` the platform's tilt cancels in the x blend
    (x_in - T theta_in): T and H_x see noise only and leave the loop, states [p_coupled, K_theta, K_x].
    """
    p, t = blocks["p_coupled"], blocks["T"]
    if tilt_subtraction:
        return _tilt_subtracted_loop_matrix(p, k_theta, k_x)
    parts = [p.A, t.A, k_theta.A, h_x.A, k_x.A]
    off = np.cumsum([0] + [a.shape[0] for a in parts])
    n = int(off[-1])
    P, T, KT, HX, KX = (slice(int(off[i]), int(off[i + 1])) for i in range(5))
    A = np.zeros((n, n), np.result_type(k_theta.A, h_x.A, k_x.A, float))
    A[P, P] = p.A
    x = np.zeros((1, n), A.dtype)
    x[:, P] = p.C[0:1]
    th = np.zeros((1, n), A.dtype)
    th[:, P] = p.C[1:2]

    def through(k, sl, y):
        A[sl] += k.B @ y
        A[sl, sl] += k.A
        u = k.D[0, 0] * y
        u[:, sl] += k.C
        return u

    y3 = through(t, T, th)
    u2 = through(k_theta, KT, th)
    u3 = through(h_x, HX, y3)
    u4 = through(k_x, KX, x + u3)
    A[P] -= p.B @ np.vstack([u4, u2])  # the minus of negative feedback, as in P
    return A


def _tilt_subtracted_loop_matrix(p, k_theta, k_x):
    """A of the coupled loop when the x blend sees no platform tilt: K_theta on theta, K_x on x (complex-step safe)."""
    parts = [p.A, k_theta.A, k_x.A]
    off = np.cumsum([0] + [a.shape[0] for a in parts])
    n = int(off[-1])
    P, KT, KX = (slice(int(off[i]), int(off[i + 1])) for i in range(3))
    A = np.zeros((n, n), np.result_type(k_theta.A, k_x.A, float))
    A[P, P] = p.A
    rows = []
    for k, sl, c in ((k_x, KX, p.C[0:1]), (k_theta, KT, p.C[1:2])):
        y = np.zeros((1, n), A.dtype)
        y[:, P] = c
        A[sl] += k.B @ y
        A[sl, sl] += k.A
        u = k.D[0, 0] * y
        u[:, sl] += k.C
        rows.append(u)
    A[P] -= p.B @ np.vstack(rows)  # [u4, u2]: the minus of negative feedback, as in P
    return A


#: The quadrature grid of :func:`h2_squared`'s fallback.
QUADRATURE_HZ = np.logspace(-6, 5, 4000)


def resonance_regions(poles, zeta_max: float = 0.05, half_widths: float = 100.0, per_half_width: int = 4,
                      f_range=(1e-6, 1e5)) -> list[np.ndarray]:
    """For each lightly damped pole (zeta < zeta_max): frequencies (Hz) evenly spaced in ln f, ``per_half_width``
    a half-width, over +-``half_widths`` half-widths of its resonance.

    A pole s = -zeta w + j w sqrt(1 - zeta^2) has |1 / (s - p)| of half-width zeta in ln f.  The points are
    evenly spaced in ln f because the trapezoid rule is spectrally accurate on an even grid of a smooth
    integrand and only second-order accurate on an uneven one (a fine patch mixed into the fixed grid, tried,
    left 1e-3 errors).
    """
    p = np.asarray(poles, complex)
    p = p[p.imag > 0]
    w = np.abs(p)
    zeta = -p.real / np.maximum(w, 1e-300)
    centre = w * np.sqrt(np.clip(1 - zeta**2, 0, 1)) / (2 * np.pi)
    keep = (zeta < zeta_max) & (centre > f_range[0]) & (centre < f_range[1])
    out = []
    for c, z in zip(centre[keep], np.maximum(zeta[keep], 1e-7)):
        n = int(2 * half_widths * per_half_width) + 1
        out.append(c * np.exp(np.linspace(-half_widths * z, half_widths * z, n)))
    return out


def refined_grid(poles) -> tuple[np.ndarray, np.ndarray]:
    """(f, is_refined): :data:`QUADRATURE_HZ`, with each of :func:`resonance_regions` of ``poles`` in place of
    the fixed grid's points it spans."""
    regions = resonance_regions(poles)
    if not regions:
        return QUADRATURE_HZ, np.zeros(QUADRATURE_HZ.size, bool)
    inside = np.zeros(QUADRATURE_HZ.size, bool)
    for r in regions:
        inside |= (QUADRATURE_HZ >= r[0]) & (QUADRATURE_HZ <= r[-1])
    extra = np.unique(np.concatenate(regions))
    f = np.union1d(QUADRATURE_HZ[~inside], extra)
    return f, ~np.isin(f, QUADRATURE_HZ)


def _golden_max(fun, lo: float, hi: float, steps: int = 30) -> tuple[float, float]:
    """(f, fun(f)) at the maximum of a unimodal ``fun`` of f over ln f in [lo, hi] (golden-section search)."""
    g = (np.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = float(fun(np.exp(c))[0]), float(fun(np.exp(d))[0])
    for _ in range(steps):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = float(fun(np.exp(c))[0])
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = float(fun(np.exp(d))[0])
    return (float(np.exp(c)), fc) if fc > fd else (float(np.exp(d)), fd)


def h2_squared(cl, output: int, rtol: float = 1e-3, power=None, f_hz=None) -> tuple[float, str]:
    """||T_w->z_output||_2^2 of a stable closed loop, and how it was obtained.

    First the Lyapunov route (balanced Gramians, both expressions
    tr(C W C^T) and tr(B^T Q B)); if the two disagree by more than ``rtol``
    (a closed loop with poles near the stability margin and nearly
    non-minimal states can defeat Bartels-Stewart), the integral
    2 int ||T(j 2 pi f)||^2 df of the state-space response is taken instead,
    by the trapezoid rule in ln f on 4000 points from 1 uHz to 100 kHz (:data:`QUADRATURE_HZ`), or on ``f_hz``
    (a design problem's :meth:`DesignProblem.scoring_grid`, refined around its lightly damped poles).
    ``power(f)``, if given, is that output's summed |T(j 2 pi f)|^2 computed another way (a design
    problem's, from P's cached response and the filters'); otherwise from ``cl``'s state space.
    """
    C, D = cl.C[output:output + 1], cl.D[output:output + 1]
    if np.any(D != 0):
        return float("inf"), "feedthrough"
    _, Bs, Cs, W, Q, _ = balanced_gramians(cl.A, cl.B, C)
    j_w, j_q = float(np.trace(Cs @ W @ Cs.T)), float(np.trace(Bs.T @ Q @ Bs))
    if j_w > 0 and j_q > 0 and abs(j_w - j_q) <= rtol * max(j_w, j_q):
        return 0.5 * (j_w + j_q), "lyapunov"
    from offline_opt.statespace import StateSpace

    sub = StateSpace(cl.A, cl.B, C, D)

    f = QUADRATURE_HZ if f_hz is None else np.asarray(f_hz, float)
    pw = power(f) if power is not None else np.sum(np.abs(sub.freqresp(f)[0]) ** 2, axis=0)
    return quadrature_h2_squared(pw, f), "quadrature" if f is QUADRATURE_HZ else "quadrature-refined"


def quadrature_h2_squared(power: np.ndarray, f_hz: np.ndarray) -> float:
    """2 int |T(j 2 pi f)|^2 df by the trapezoid rule in ln f, from the summed |T|^2 ``power`` on ``f_hz``.

    >>> f = np.logspace(-6, 6, 4001)
    >>> round(quadrature_h2_squared(1 / (1 + (2 * np.pi * f) ** 2), f), 5)   # 1/(s + 1): ||.||_2^2 = 1/2
    0.5
    """
    f = np.asarray(f_hz, float)
    return float(np.trapezoid(2 * f * np.asarray(power, float), np.log(f)))


def hinf_norm(A, B, C, D, with_frequency: bool = False):
    """H-infinity norm of a stable system by slycot's AB13DD (exact, Hamiltonian level sets); and its frequency (Hz)."""
    import control

    sys = control.ss(A, B, C, D)
    gpeak, wpeak = control.linfnorm(sys, tol=1e-8)
    return (float(gpeak), float(wpeak) / (2 * np.pi)) if with_frequency else float(gpeak)
