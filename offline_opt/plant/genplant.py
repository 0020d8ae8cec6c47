"""The generalized plant of the paper's Appendix C, as one state-space model.

Inputs, in this order (the contract)::

    [w_theta_dist, w_theta_sens, w_theta_disp, w_x_dist, w_x_sens, w_x_disp, u1, u2, u3, u4]

Outputs::

    [z1, z2, y1, y2, y3, y4]

The filters close the loops positively, u = K y with
u1 = H_theta(y1), u2 = K_theta(y2), u3 = H_x(y3), u4 = K_x(y4); the minus
signs of negative feedback live in P, as in the paper's P~::

    theta = eta_th_dist w_th_dist - p_theta u2        x = eta_x_dist w_x_dist - p_x u4
    z1 = W_theta theta                                 z2 = O_alpha W_x x
    y1 = eta_th_sens w_th_sens - eta_th_disp w_th_disp
    y2 = theta + eta_th_disp w_th_disp + u1            (the blended tilt signal)
    y3 = T theta + eta_x_sens w_x_sens - eta_x_disp w_x_disp
    y4 = x + eta_x_disp w_x_disp + u3                  (the blended x signal)

Units inside P (for conditioning; undone by :attr:`GeneralizedPlant.to_si`):
theta and its sensor signals in nrad, x and its signals in nm; the actuator
inputs are in the acceleration basis, u2 the commanded angular acceleration in
nrad/s^2 (torque = J_yy u2 1e-9) and u4 the commanded acceleration in nm/s^2
(force = m_u u4 1e-9), so p_theta and p_x are unit-inertia oscillators.  The
blending inputs u1 and u3 are in nrad and nm.  The weights are
fitted in the acceleration basis, W_acc = 1/(omega^2 xi) in 1/(nm/s^2) and
1/(nrad/s^2), which spans two decades where 1/xi spans nine, and realised
as W = s^2 W_acc with the double zero at the origin exact.  SI filters follow as
K_theta_SI = J_yy K_theta (N m/rad), K_x_SI = m_u K_x (N/m), H unchanged.

That is the paper's P (``synthesis.design_plant: diagonal``): p_x and p_theta
are the diagonal entries of the coupled ISI's actuator response and G~ the
diagonal entries of its ground response, as the paper's SISO loops use them,
and the displacement sensors' error (ground and readout) is a source of its own.

``design_plant: coupled`` holds the platform the nodes simulate: theta and x
are the coupled ISI's response to both ground inputs (g_x lambda_x w_x_dist,
g_theta w_theta_dist) and both actuators, and the displacement sensors see that
same ground (the graph's x_disp = x - x_g + readout), so ``w_*_disp`` is the
HoQI readout alone::

    [x, theta] = G(s) [g_x w_x_dist, g_th w_th_dist] - p(s) [u4, u2]
    y1 = eta_th_sens w_th_sens + g_th w_th_dist - hoqi_th w_th_disp
    y2 = theta - g_th w_th_dist + hoqi_th w_th_disp + u1
    y3 = T theta + eta_x_sens w_x_sens + g_x w_x_dist - hoqi_x w_x_disp
    y4 = x - g_x w_x_dist + hoqi_x w_x_disp + u3

Two structure options act on either (``synthesis.tilt_subtraction``: y3 holds
-T eta_th_sens w_th_sens in place of T theta; ``synthesis.actuator_decoupling``:
u4 and u2 drive the force and torque combinations of :func:`actuation_matrix`).
One wiring (:func:`wiring`) builds both the state space and the frequency response.

Examples
--------
>>> from offline_opt.models.configuration import load_configuration
>>> gp = build_generalized_plant(load_configuration("omnisens"))
>>> gp.inputs[:3], gp.outputs
(('w_theta_dist', 'w_theta_sens', 'w_theta_disp'), ('z1', 'z2', 'y1', 'y2', 'y3', 'y4'))
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np

from offline_opt.models.configuration import Configuration
from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.sources import source as graph_source

from .fitting import AsdFit
from .oustaloup import OustaloupWeight
from offline_opt.statespace import StateSpace, zpk_to_ss
from offline_opt.models.tilt import tilt_coupling_ss

INPUTS = ("w_theta_dist", "w_theta_sens", "w_theta_disp", "w_x_dist", "w_x_sens", "w_x_disp", "u1", "u2", "u3", "u4")
OUTPUTS = ("z1", "z2", "y1", "y2", "y3", "y4")
NM = 1e9  # nm per m, nrad per rad


class _Interconnection:
    """Blocks wired in order: each block's input is a linear combination of known signals."""

    def __init__(self, inputs):
        self.inputs = list(inputs)
        m = len(self.inputs)
        self.A = np.zeros((0, 0))
        self.B = np.zeros((0, m))
        self.signals: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for j, name in enumerate(self.inputs):
            d = np.zeros(m)
            d[j] = 1.0
            self.signals[name] = (np.zeros(0), d)

    def _expr(self, terms: dict[str, float]):
        n, m = self.A.shape[0], len(self.inputs)
        c, d = np.zeros(n), np.zeros(m)
        for name, coef in terms.items():
            ci, di = self.signals[name]
            c[: ci.size] += coef * ci
            d += coef * di
        return c, d

    def sum(self, name: str, terms: dict[str, float]) -> None:
        self.signals[name] = self._expr(terms)

    def block(self, name: str, sys: StateSpace, terms: dict[str, float]) -> None:
        """A SISO block whose input is the combination ``terms``."""
        self.block_mimo([name], sys, [terms])

    def block_mimo(self, names: list[str], sys: StateSpace, inputs: list[dict[str, float]]) -> None:
        """A multi-input, multi-output block: input k is the combination ``inputs[k]``, output j is ``names[j]``."""
        exprs = [self._expr(t) for t in inputs]
        n, k = self.A.shape[0], sys.nstates
        C_in, D_in = np.array([e[0] for e in exprs]).reshape(len(exprs), n), np.array([e[1] for e in exprs])
        A = np.zeros((n + k, n + k))
        A[:n, :n] = self.A
        A[n:, :n] = sys.B @ C_in
        A[n:, n:] = sys.A
        self.A = A
        self.B = np.vstack([self.B, sys.B @ D_in])
        for j, name in enumerate(names):
            self.signals[name] = (np.concatenate([sys.D[j] @ C_in, sys.C[j]]), sys.D[j] @ D_in)

    def system(self, outputs) -> StateSpace:
        n = self.A.shape[0]
        C = np.array([np.pad(self.signals[o][0], (0, n - self.signals[o][0].size)) for o in outputs])
        D = np.array([self.signals[o][1] for o in outputs])
        return StateSpace(self.A, self.B, C, D)


class _FrequencyInterconnection:
    """The same wiring on the j omega axis: every signal is its response to each input, shape (inputs, nf).

    Each block is evaluated on its own, from its accurate response (the fits from their zeros and poles),
    so no digits are lost to the dynamic range of the whole.
    """

    def __init__(self, inputs, nf: int):
        m = len(inputs)
        self.signals: dict[str, np.ndarray] = {}
        for j, name in enumerate(inputs):
            unit = np.zeros((m, nf), complex)
            unit[j] = 1.0
            self.signals[name] = unit
        self._shape = (m, nf)

    def _expr(self, terms: dict[str, float]) -> np.ndarray:
        out = np.zeros(self._shape, complex)
        for name, coef in terms.items():
            out += coef * self.signals[name]
        return out

    def sum(self, name: str, terms: dict[str, float]) -> None:
        self.signals[name] = self._expr(terms)

    def block_mimo(self, names, response: np.ndarray, inputs) -> None:
        """``response``: (nf,) for a SISO block, (outputs, inputs, nf) for a MIMO one."""
        exprs = [self._expr(t) for t in inputs]
        if response.ndim == 1:
            self.signals[names[0]] = response * exprs[0]
            return
        for j, name in enumerate(names):
            out = np.zeros(self._shape, complex)
            for k, e in enumerate(exprs):
                out += response[j, k] * e
            self.signals[name] = out


def _wire(net, steps, block) -> None:
    """Apply the wiring ``steps`` to an interconnection; ``block(name)`` gives what a block step needs."""
    for step in steps:
        if step[0] == "sum":
            net.sum(step[1], step[2])
        else:
            _, names, name, inputs = step
            net.block_mimo(list(names), block(name), list(inputs))


def wiring(coupled: bool, tilt_subtraction: bool = False) -> list[tuple]:
    """P, once: the blocks and sums that make it, in order, for the state space and the frequency response.

    A step is ``("block", outputs, block name, inputs)`` (input k of the block is the combination
    ``inputs[k]`` of known signals) or ``("sum", name, terms)``.

    Diagonal P (the paper's Appendix C): the ground reaches each loop through the ISI's diagonal G~, each
    actuator moves its own loop only, and the displacement sensor's error as an inertial measurement
    (ground and readout) is a source of its own, ``w_*_disp``.  Coupled P (the platform the nodes run):
    the ground and the actuators act through the ISI's 2x2 responses, and the displacement sensors see the
    same ground that moves the platform (x_disp = x - x_g + readout, ``w_*_disp`` the readout alone), as
    the graph's sensors do (offline_opt.models.sources).  ``tilt_subtraction``: the horizontal inertial
    sensor enters the blend as x_in - T theta_in.
    """
    if coupled:
        steps = [("block", ("gx",), "ground_x", ({"w_x_dist": 1.0},)),
                 ("block", ("gth",), "ground_theta", ({"w_theta_dist": 1.0},)),
                 ("block", ("x_dist", "th_dist"), "G_ground", ({"gx": 1.0}, {"gth": 1.0})),
                 ("block", ("x_act", "th_act"), "p_coupled", ({"u4": 1.0}, {"u2": 1.0}))]
    else:
        steps = [("block", ("th_dist",), "eta_theta_dist", ({"w_theta_dist": 1.0},)),
                 ("block", ("th_act",), "p_theta", ({"u2": 1.0},)),
                 ("block", ("x_dist",), "eta_x_dist", ({"w_x_dist": 1.0},)),
                 ("block", ("x_act",), "p_x", ({"u4": 1.0},))]
    steps += [("sum", "theta", {"th_dist": 1.0, "th_act": -1.0}),
              ("sum", "x", {"x_dist": 1.0, "x_act": -1.0})]
    for loop in ("theta", "x"):
        steps.append(("block", (f"{loop}_sens",), f"eta_{loop}_sens", ({f"w_{loop}_sens": 1.0},)))
        if coupled:
            steps.append(("block", (f"{loop}_hoqi",), f"hoqi_{loop}", ({f"w_{loop}_disp": 1.0},)))
        else:
            steps.append(("block", (f"{loop}_disp",), f"eta_{loop}_disp", ({f"w_{loop}_disp": 1.0},)))
    steps += [("block", ("z1",), "W_theta", ({"theta": 1.0},)),
              ("block", ("z2",), "W_x", ({"x": 1.0},))]
    if tilt_subtraction:  # x_in - T theta_in: the platform's tilt cancels, T times the tilt sensor's noise stays
        steps.append(("block", ("tilt",), "T", ({"theta_sens": -1.0},)))
    else:
        steps.append(("block", ("tilt",), "T", ({"theta": 1.0},)))
    if coupled:
        # x_disp = x - x_g + n_hoqi, x_in = x + T theta + n_sens: y3 = x_in - x_disp, y4 = x_disp + u3; likewise theta
        steps += [("sum", "y1", {"theta_sens": 1.0, "gth": 1.0, "theta_hoqi": -1.0}),
                  ("sum", "y2", {"theta": 1.0, "gth": -1.0, "theta_hoqi": 1.0, "u1": 1.0}),
                  ("sum", "y3", {"tilt": 1.0, "x_sens": 1.0, "gx": 1.0, "x_hoqi": -1.0}),
                  ("sum", "y4", {"x": 1.0, "gx": -1.0, "x_hoqi": 1.0, "u3": 1.0})]
    else:
        steps += [("sum", "y1", {"theta_sens": 1.0, "theta_disp": -1.0}),
                  ("sum", "y2", {"theta": 1.0, "theta_disp": 1.0, "u1": 1.0}),
                  ("sum", "y3", {"tilt": 1.0, "x_sens": 1.0, "x_disp": -1.0}),
                  ("sum", "y4", {"x": 1.0, "x_disp": 1.0, "u3": 1.0})]
    return steps


@dataclasses.dataclass(frozen=True)
class GeneralizedPlant:
    """P in scaled units, its building blocks and the fits behind them."""

    ss: StateSpace
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    blocks: dict  #: name -> StateSpace in P's units (SISO, but G_ground: the ISI's 2x2 ground response)
    fits: dict  #: name -> AsdFit
    weight_alpha: OustaloupWeight
    to_si: dict  #: filter name -> factor: SI filter = factor * scaled filter
    config: Configuration
    coupled: bool = False  #: the ISI's cross terms (ground and actuators) in P, not its diagonal only

    @property
    def states(self) -> int:
        return self.ss.nstates

    def poles(self) -> np.ndarray:
        """P's poles, block by block: P is a cascade of its blocks (no loop closes inside it), so its poles are
        theirs.  The eigenvalues of the whole ~90-state A are not that accurate: its slow poles, from 1e-4 Hz,
        sit beside couplings of 1e8 and scatter by ~1e-3 rad/s, some into the right half plane."""
        names = [step[2] for step in wiring(self.coupled, self.config.synthesis.tilt_subtraction) if step[0] == "block"]
        return np.concatenate([self.blocks[name].poles() for name in names])

    def freqresp(self, f_hz) -> np.ndarray:
        """P(j 2 pi f), shape (6, 10, n), from the blocks' own responses through the same wiring as ``ss``."""
        return self.signal_response(f_hz, self.outputs)

    def signal_response(self, f_hz, signals, overrides: dict | None = None) -> np.ndarray:
        """The response of named signals of P's wiring (outputs, or internal ones such as "x" and "theta") to
        each of P's inputs: shape (len(signals), 10, n).  ``overrides``: block name -> its response on f_hz,
        in place of the block's own (a prediction puts the exact source ASDs in place of the colouring fits)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        cache: dict[str, np.ndarray] = dict(overrides or {})

        def response(name: str) -> np.ndarray:
            if name not in cache:
                cache[name] = self._block_response(name, f, response)
            return cache[name]

        net = _FrequencyInterconnection(self.inputs, f.size)
        _wire(net, wiring(self.coupled, self.config.synthesis.tilt_subtraction), response)
        return np.array([net.signals[name] for name in signals])

    def _block_response(self, name: str, f: np.ndarray, response) -> np.ndarray:
        """One block on the j omega axis: the ISI's and the tilt's from their realisations, the colouring filters
        and weights from their fits' zeros and poles (W = s^2 W_acc with the double zero exact)."""
        s = 2j * np.pi * f
        if name in ("G_ground", "p_coupled"):
            return self.blocks[name].freqresp(f)
        if name in ("p_theta", "p_x", "T"):
            return self.blocks[name].freqresp(f)[0, 0]
        if name == "ground_theta":
            return self.fits["g_theta"].response(f)
        if name == "ground_x":
            w = self.config.weights
            lam = (s + 2 * np.pi * w.lambda_zero_hz) / (s + 2 * np.pi * w.lambda_pole_hz)
            return self.fits["g_x"].response(f) * lam
        if name == "eta_theta_dist":
            return response("ground_theta") * response("G_ground")[1, 1]
        if name == "eta_x_dist":
            return response("ground_x") * response("G_ground")[0, 0]
        if name == "hoqi_x":
            return self.fits["hoqi"].response(f)
        if name == "hoqi_theta":
            return self.fits["hoqi"].response(f) / self.config.sensors.displacement_lever_arm_m
        if name == "W_theta":
            return self.fits["W_theta"].response(f) * s**2
        if name == "W_x":
            return self.fits["W_x"].response(f) * self.weight_alpha.response(f) * s**2
        return self.fits[name].response(f)  # eta_{theta,x}_{sens,disp}


def fit_colouring_filters(cfg: Configuration) -> dict[str, AsdFit]:
    """Fit every colouring filter and weight of a configuration (in nm / nrad).

    The fits are a function of the configuration alone, and take seconds: they are made once per process
    and configuration (the returned dict is shared; AsdFit is frozen), and kept on disk between processes
    (:mod:`offline_opt.plant.fit_cache`).
    """
    return dict(_fits(cfg))


@functools.lru_cache(maxsize=8)
def _fits(cfg: Configuration) -> tuple:
    from . import fit_cache

    return tuple(fit_cache.fit_all(fit_specs(cfg)).items())


def fits_are_stored(cfg: Configuration) -> bool:
    """Whether every fit of ``cfg`` is in the disk cache already (building P then takes no fitting)."""
    from . import fit_cache

    return not fit_cache.missing(fit_specs(cfg))


def fit_specs(cfg: Configuration) -> list:
    """The fits that P of ``cfg`` is made of (offline_opt.plant.fit_cache.FitSpec), in nm / nrad."""
    from .fit_cache import FitSpec

    nm = NoiseModels(cfg)
    fp = cfg.fit
    kw = dict(band_hz=fp.band_hz, target_db=fp.target_db, max_order=fp.max_order, per_decade=fp.per_decade)
    # The noises up to the node's Nyquist: beyond the design band the ground falls faster than its fit's last
    # slope (the g_x fit to 100 Hz was 2.7x high at 200 Hz and 15x at 512 Hz), and the high-frequency rule,
    # closed against open loop up to fs/2, would then pass on the design plant and fail in the bag.
    # Down to noise_bottom_hz where a low-frequency rule looks below the band.
    noise_kw = dict(kw, band_hz=fp.noise_band_hz)
    specs = [FitSpec("g_x", lambda f: NM * nm.ground("x", f), noise_kw),
             FitSpec("g_theta", lambda f: NM * nm.ground("theta", f), noise_kw)]
    for loop in ("theta", "x"):
        # the inertial sensor's own noise (its tilt term is P's T theta, not a source)
        specs.append(FitSpec(f"eta_{loop}_sens", lambda f, l=loop: NM * graph_source(f"inertial_{l}").asd(nm, f),
                             noise_kw))
        if not nm.coupled:  # the coupled P's displacement sensors see the platform's own ground and the readout
            specs.append(FitSpec(f"eta_{loop}_disp", lambda f, l=loop: NM * nm.asd(l, "disp", f), noise_kw))
        # The weight is fitted in the acceleration basis, W_acc = 1 / (omega^2 xi): about
        # two decades of range where 1/xi spans nine (the paper's reason for this basis).
        # Three roll-off poles beyond the band keep W_p = s^2 W_acc strictly proper (no D + C x
        # cancellation where W_p is small).
        # From weight_bottom_hz: the cost integrates W below the band as well, where a fit from band_hz[0] up
        # extrapolates differently under each BLAS kernel (BRS-T360: 50-65 % of its cost squared at 1-10 mHz).
        specs.append(FitSpec(f"W_{loop}", lambda f, l=loop: 1.0 / (NM * (2 * np.pi * f) ** 2 * nm.xi(l, f)),
                             dict(kw, band_hz=fp.weight_band_hz, rolloff_poles=3)))
    # The HoQI readout on its own: the coupled P's displacement-sensor noise (the tilt pair's over the lever arm);
    # inside eta_disp on the diagonal P.
    specs.append(FitSpec("hoqi", lambda f: NM * graph_source("hoqi_x").asd(nm, f), noise_kw))
    return specs


def _times_s_squared(fit: AsdFit, f_lo_hz: float, also: OustaloupWeight | None = None) -> StateSpace:
    """W_p = s^2 W_acc, realised as [W_acc (s + a)(s + b)] then [s^2 / ((s + a)(s + b))].

    An exact identity; with a, b at the bottom of the band the double zero at
    the origin sits in a section whose response is of order one in band, so
    no digits are lost to the D + C x cancellation of a high-gain section.
    """
    a, b = 2 * np.pi * f_lo_hz, 2 * np.pi * f_lo_hz * 1.3
    zeros, poles, gain = np.concatenate([fit.zeros, [-a, -b]]), fit.poles, fit.gain
    if also is not None:  # one cascade for the product (a series of two loses digits)
        zeros, poles, gain = (np.concatenate([zeros, also.zeros]), np.concatenate([poles, also.all_poles]),
                              gain * also.total_gain)
    return zpk_to_ss(zeros, poles, gain).series(zpk_to_ss([0.0, 0.0], [-a, -b], 1.0))


def _diagonal(a: StateSpace, b: StateSpace) -> StateSpace:
    """diag(a, b) of two SISO systems."""
    na, nb = a.nstates, b.nstates
    A = np.block([[a.A, np.zeros((na, nb))], [np.zeros((nb, na)), b.A]])
    B = np.block([[a.B, np.zeros((na, 1))], [np.zeros((nb, 1)), b.B]])
    C = np.block([[a.C, np.zeros((1, nb))], [np.zeros((1, na)), b.C]])
    return StateSpace(A, B, C, np.diag([a.D[0, 0], b.D[0, 0]]))


def actuation_delay(delay_s: float) -> StateSpace:
    """First-order Pade approximant of exp(-s tau): (1 - s tau/2) / (1 + s tau/2)."""
    w = 2.0 / delay_s
    return zpk_to_ss([w], [-w], -1.0)


def converter_filters(cfg: Configuration) -> StateSpace | None:
    """The AA filter of the ADCs and the AI filter of the DACs in series (continuous Butterworths, unit DC gain),
    or None where the configuration has no instrument chain, or both converters are off.

    Every path through the controller crosses both: each sensor channel's ADC (the same AA filter on every
    channel) and each command's DAC.  A scalar filter on every input of a linear controller equals that filter
    on each of its outputs, so on the design plant they stand, as the delay does, on the actuator inputs u2 and
    u4, and the design sees the phase they cost at its crossovers (at 23 Hz, 12.5 deg on OmniSens' x loop;
    docs/instrument_chain.md).  The calibration undoes each instrument's response up to
    ``chain.calibration.high_hz`` (2 kHz): what it leaves (a pole there) is not on the design plant.

    >>> from offline_opt.models.configuration import load_configuration
    >>> converter_filters(load_configuration("omnisens")) is None, converter_filters(load_configuration("omnisens_chain")).nstates
    (True, 4)
    """
    from offline_opt.models.instruments import butterworth_poles

    chain = getattr(cfg, "chain", None)
    if chain is None or not chain.active:
        return None
    poles = []
    if chain.adc.enabled:
        poles += list(butterworth_poles(chain.adc.aa_order, 2 * np.pi * chain.adc.aa_hz))
    if chain.dac.enabled:
        poles += list(butterworth_poles(chain.dac.ai_order, 2 * np.pi * chain.dac.ai_hz))
    if not poles:
        return None
    return zpk_to_ss([], poles, float(np.real(np.prod(-np.asarray(poles)))))


def build_generalized_plant(cfg: Configuration, fits: dict[str, AsdFit] | None = None,
                            actuation_delay_s: float = 0.0, weight_rolloff: bool = True,
                            converters: bool = False) -> GeneralizedPlant:
    """Assemble P (Appendix C) for a configuration, prescaled for conditioning.

    ``actuation_delay_s`` > 0 puts a first-order Pade delay on the actuator
    inputs u2 and u4 (the controller's compute delay plus half a sample of
    zero-order hold), so that a design made on P keeps its margins at the
    node rate.  The blending inputs u1 and u3 are computed in the same
    sample as the blend they join, so they are not delayed.
    ``converters``: the instrument chain's AA and AI filters go there too (:func:`converter_filters`; nothing
    where the configuration has no chain).
    ``weight_rolloff=False`` leaves the z2 weight's roll-off (``weights.rolloff_hz``) out: the paper's
    weight, flat beyond the Oustaloup band, whose H2 cost ``summary.json`` reports as ``h2_cost_paper_weight``.
    """
    models = NoiseModels(cfg)
    fits = fits or fit_colouring_filters(cfg)
    isi = models.isi
    g2p = isi.ground_to_platform()
    act = isi.actuator_to_platform()
    w = cfg.weights
    lam = zpk_to_ss([-2 * np.pi * w.lambda_zero_hz], [-2 * np.pi * w.lambda_pole_hz], 1.0)
    oust = OustaloupWeight(w.alpha, cfg.fit.band_hz, w.oustaloup_sections_per_decade,
                           rolloff_hz=w.rolloff_hz if weight_rolloff else 0.0,
                           rolloff_order=w.rolloff_order if weight_rolloff else 0)
    blocks = {
        "eta_theta_dist": fits["g_theta"].ss().series(g2p.select([1], [1])),
        "eta_x_dist": fits["g_x"].ss().series(lam).series(g2p.select([0], [0])),
        "eta_theta_sens": fits["eta_theta_sens"].ss(),
        "eta_x_sens": fits["eta_x_sens"].ss(),
        "hoqi_x": fits["hoqi"].ss(),
        "hoqi_theta": fits["hoqi"].ss(scale=1.0 / cfg.sensors.displacement_lever_arm_m),
    }
    blocks |= {name: fits[name].ss() for name in ("eta_theta_disp", "eta_x_disp") if name in fits}
    # The whole 2x2 actuator response, inputs [u4, u2] and outputs [x, theta] in P's units (the coupled P's, and
    # on the diagonal P the loop its cross terms close, which the design must hold too); with the actuator
    # decoupling, u4 and u2 drive the combinations actuation_matrix(cfg) gives.
    M = actuation_matrix(cfg)
    if np.array_equal(M, np.eye(2)):
        blocks["p_theta"] = act.select([1], [1]).scaled(out_scale=cfg.isi.J_yy)
        blocks["p_x"] = act.select([0], [0]).scaled(out_scale=cfg.isi.m_u)
        blocks["p_coupled"] = act.scaled(in_scale=[cfg.isi.m_u, cfg.isi.J_yy])
    else:
        m_in = M @ np.diag([cfg.isi.m_u, cfg.isi.J_yy])
        blocks["p_coupled"] = StateSpace(act.A, act.B @ m_in, act.C, act.D @ m_in)
        blocks["p_theta"] = blocks["p_coupled"].select([1], [1])
        blocks["p_x"] = blocks["p_coupled"].select([0], [0])
    chain = converter_filters(cfg) if converters else None
    if chain is not None:
        blocks["p_theta"] = chain.series(blocks["p_theta"])
        blocks["p_x"] = chain.series(blocks["p_x"])
        blocks["p_coupled"] = _diagonal(chain, chain).series(blocks["p_coupled"])
    if actuation_delay_s > 0:
        delay = actuation_delay(actuation_delay_s)
        blocks["p_theta"] = delay.series(blocks["p_theta"])
        blocks["p_x"] = delay.series(blocks["p_x"])
        blocks["p_coupled"] = _diagonal(delay, delay).series(blocks["p_coupled"])
    blocks |= {
        "W_theta": _times_s_squared(fits["W_theta"], cfg.fit.band_hz[0]),
        "W_x": _times_s_squared(fits["W_x"], cfg.fit.band_hz[0], also=oust),
        "T": tilt_coupling_ss(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz),
    }
    blocks["ground_x"] = fits["g_x"].ss().series(lam)
    blocks["ground_theta"] = fits["g_theta"].ss()
    blocks["G_ground"] = g2p  # the full 2x2 ground response
    coupled = cfg.synthesis.design_plant == "coupled"
    net = _Interconnection(INPUTS)
    _wire(net, wiring(coupled, cfg.synthesis.tilt_subtraction), lambda name: blocks[name])
    P = net.system(OUTPUTS).prescaled()
    to_si = {"H_theta": 1.0, "K_theta": cfg.isi.J_yy, "H_x": 1.0, "K_x": cfg.isi.m_u}
    return GeneralizedPlant(P, INPUTS, OUTPUTS, blocks, fits, oust, to_si, cfg, coupled)


def actuation_matrix(cfg: Configuration) -> np.ndarray:
    """[F_x, tau_y] = M [x command, theta command] (SI): the identity, or with synthesis.actuator_decoupling
    the ISI's static Cartesian basis (:meth:`IsiModel.decoupling_matrix`)."""
    if cfg.synthesis.actuator_decoupling:
        from offline_opt.models.isi import IsiModel

        return IsiModel(cfg.isi).decoupling_matrix()
    return np.eye(2)


def design_plants(cfg: Configuration, fs: float) -> tuple[GeneralizedPlant, GeneralizedPlant]:
    """(design plant, physical plant) at node rate ``fs``, one set of fits for both.

    The design plant carries the node's actuation delay (``synthesis.delay_samples``, Pade) and, with an
    instrument chain, its AA and AI filters (:func:`converter_filters`), so that a design keeps its margins
    when sampled behind the converters; the physical one, without them, is the contract's (export, exact
    checks, the discrete check with the exact delay; the chain's own check is synthesis.chain_check's).
    """
    gp_design = build_generalized_plant(cfg, actuation_delay_s=cfg.synthesis.delay_samples / fs, converters=True)
    return gp_design, build_generalized_plant(cfg, fits=gp_design.fits)


def lft_matrices(P: StateSpace, Ak, Bk, Ck, Dk, n_u: int = 4):
    """Closed-loop (A, B, C, D) of P with u = K y, K = (Ak, Bk, Ck, Dk) (positive interconnection).

    u = Ck xk + Dk y and y = C2 x + D21 w + D22 u form an algebraic loop,
    solved by E = (I - Dk D22)^-1.  Plain array arithmetic, so complex
    filter matrices (a complex step) pass through unchanged.
    """
    ny_tot, nu_tot = P.shape
    nz, nw = ny_tot - n_u, nu_tot - n_u
    A, B1, B2 = P.A, P.B[:, :nw], P.B[:, nw:]
    C1, C2 = P.C[:nz], P.C[nz:]
    D11, D12, D21, D22 = P.D[:nz, :nw], P.D[:nz, nw:], P.D[nz:, :nw], P.D[nz:, nw:]
    E = np.linalg.inv(np.eye(n_u) - Dk @ D22)
    Du_x, Du_xk, Du_w = E @ Dk @ C2, E @ Ck, E @ Dk @ D21
    Acl = np.block([[A + B2 @ Du_x, B2 @ Du_xk], [Bk @ (C2 + D22 @ Du_x), Ak + Bk @ D22 @ Du_xk]])
    Bcl = np.vstack([B1 + B2 @ Du_w, Bk @ (D21 + D22 @ Du_w)])
    Ccl = np.hstack([C1 + D12 @ Du_x, D12 @ Du_xk])
    Dcl = D11 + D12 @ Du_w
    return Acl, Bcl, Ccl, Dcl


def close_loop(P: StateSpace, filters: list[StateSpace], n_u: int = 4) -> StateSpace:
    """Closed loop w -> z of P with u = diag(filters) y (positive interconnection).

    ``filters`` are the SISO systems [H_theta, K_theta, H_x, K_x] in P's units.
    """
    from offline_opt.statespace import block_diag

    K = block_diag(*filters)
    return StateSpace(*lft_matrices(P, K.A, K.B, K.C, K.D, n_u)).prescaled()


def lft_response(P_f: np.ndarray, filters_f: list[np.ndarray], n_u: int = 4) -> np.ndarray:
    """Closed loop w -> z on a frequency grid from P(j w), (ny, nu, nf), and the filters' responses.

    :func:`closed_loop_lft` in the (ny, nu, nf) layout of :meth:`StateSpace.freqresp`, for a plot or a test;
    it agrees with :func:`close_loop` to rounding (see the tests).
    """
    T = closed_loop_lft(np.moveaxis(P_f, -1, 0), np.stack([np.asarray(flt) for flt in filters_f], 1), n_u=n_u)
    return np.moveaxis(T, 0, -1)


def closed_loop_lft(P: np.ndarray, Kv: np.ndarray, parts: bool = False, n_u: int = 4):
    """The closed loop T = P11 + P12 K M P21, M = (I - P22 K)^-1, on a grid: the one place it is formed.

    ``P`` is the generalized plant's response, (nf, ny, nu), its last ``n_u`` outputs the measurements and
    its last ``n_u`` inputs the filters' outputs (Appendix C's partition: (nf, 6, 10)); ``Kv`` the filters'
    responses, (nf, n_u), K = diag(Kv).  ``parts``: also a = P12 N and b = M P21 (N = (I - K P22)^-1), whose products
    with dK are T's derivatives (dT = a dK b), for the gradient.

    >>> P = np.zeros((1, 6, 10), complex); P[0, 0, 0] = 1.0; P[0, 0, 6] = 1.0; P[0, 2, 0] = 1.0
    >>> P[0, 2, 6] = 0.5                                   # z1 = w + u, y = w + u/2, u = k y
    >>> T = closed_loop_lft(P, np.array([[1.0, 0, 0, 0]]))
    >>> complex(T[0, 0, 0])                                # 1 + k / (1 - k/2) at k = 1: 3
    (3+0j)
    """
    nz, nw = P.shape[1] - n_u, P.shape[2] - n_u
    P11, P12, P21, P22 = P[:, :nz, :nw], P[:, :nz, nw:], P[:, nz:, :nw], P[:, nz:, nw:]
    eye = np.eye(n_u)
    Kd = Kv[:, :, None] * eye
    M = np.linalg.inv(eye - P22 @ Kd)
    T = P11 + P12 @ Kd @ M @ P21
    if not parts:
        return T
    N = np.linalg.inv(eye - Kd @ P22)
    return T, P12 @ N, M @ P21
