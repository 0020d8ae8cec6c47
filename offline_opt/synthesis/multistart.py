"""Joint fixed-order synthesis of K_x, K_theta, H_x and H_theta from many seeded starts.

Each start is a local optimisation of the frequency-grid problem

    minimise   ln ||T_w->z2||_2^2                    (grid, analytic gradient; z2 weighted in band)
    subject to |T_w->z1(j w_k)| <= gamma  for every grid frequency w_k
               damped spectral abscissa of each loop (K_theta p_theta, K_x p_x, and the loop the
               coupled ISI's cross terms close) <= -margin
               |1 / (1 + K p)| <= max_sensitivity on each SISO loop
               closed / open loop <= high_frequency_ratio in every 1/3-octave band above 10 Hz
               (and, if set, <= low_frequency_ratio in every 1/3-octave band below the design band)

(the H-infinity constraint discretised on a grid that is dense around the
platform modes, the paper's constraint set K of Sec. 3), solved by SLSQP
with the stability constraint's gradient from eigenvalue perturbation
theory.  This is a smooth, discretised stand-in for the nonsmooth
(Apkarian-Noll) descent of systune.  Every result is
then re-scored exactly (:meth:`DesignProblem.exact`: H2 by the quadrature refined around the lightly damped
poles unless Lyapunov's two expressions agree, H-infinity as the peak of P's accurate response, eigenvalues); if
the exact H-infinity norm exceeds gamma, the exact peak's frequency is added
to the constraint grid (peak refinement) and the start goes on, up to three
times, with the grid bound also tightened by the ratio from the second.  Starts are independent and seeded by
(seed, start index), so the result does not depend on the number of jobs.

Examples
--------
>>> orders = Orders(K_x=2, K_theta=2, H_x=1, H_theta=1)
>>> orders.in_contract_order(), orders.total
([1, 2, 1, 2], 6)
"""
from __future__ import annotations

import copy
import dataclasses
import time

import numpy as np
import scipy.optimize

from offline_opt.plant.genplant import GeneralizedPlant
from .objective import FILTER_NAMES, Constraints, DesignProblem
from .tunable import TunableFilter


@dataclasses.dataclass(frozen=True)
class Orders:
    """States of each tunable filter (the paper's Table 2 columns)."""

    K_x: int
    K_theta: int
    H_x: int
    H_theta: int

    def in_contract_order(self) -> list[int]:
        """The orders as P's filters are closed: [H_theta, K_theta, H_x, K_x] (objective.FILTER_NAMES)."""
        return [getattr(self, name) for name in FILTER_NAMES]

    @property
    def total(self) -> int:
        """States of all four filters together."""
        return self.K_x + self.K_theta + self.H_x + self.H_theta


def design_grid() -> np.ndarray:
    """The optimiser's frequency grid (Hz).

    50 points per decade over 1 mHz-1 kHz, 250 per decade over 0.3-6 Hz (the
    platform modes), and 15 per decade out to 1 uHz and 10 kHz: without the
    far ends an optimiser parks closed-loop poles below the grid, where the
    grid H2 cannot see them.
    """
    tails = np.concatenate([np.logspace(-6, -3, 46), np.logspace(3, 4, 16)])
    coarse = np.logspace(-3, 3, 301)
    fine = np.logspace(np.log10(0.3), np.log10(6.0), int(250 * np.log10(20)) + 1)
    return np.unique(np.concatenate([tails, coarse, fine]))


def blend_frequency(models, loop: str) -> float:
    """Where the inertial sensor's noise crosses below the displacement sensor's (Hz)."""
    f = np.logspace(-3, 2, 500)
    ratio = models.asd(loop, "sens", f) / models.asd(loop, "disp", f)
    below = np.nonzero(ratio < 1)[0]
    return float(f[below[0]]) if below.size else 1.0


def _k_initial(order: int, f_u: float, f_lo: float, plant_resp, rng, jitter: float) -> TunableFilter:
    """Lead-lag loop shape: boost below f_lo, two zeros at f_u/4, roll-off from 4 f_u; |K p| = 1 at f_u.

    Against the unit-inertia plant (slope -2 above the platform modes) this
    crosses over with slope -1 and about 40 degrees of phase margin.
    """
    w = 2 * np.pi
    spread = lambda: float(np.exp(jitter * rng.standard_normal()))
    n_zeros = min(2, order - 1)
    zeros = [-w * f_u / 4 * spread() for _ in range(n_zeros)]
    poles = [-w * f_lo * spread()]
    rest = order - 1
    if rest % 2:
        poles.append(-w * f_u * 4 * spread())
    for i in range(rest // 2):
        wp = w * f_u * 8 * spread() * (1.5**i)
        poles += [complex(-0.7 * wp, 0.714 * wp), complex(-0.7 * wp, -0.714 * wp)]
    k = TunableFilter.from_zpk("K", zeros, poles, 1.0)
    mag = abs(k.response(k.params, [f_u])[0] * plant_resp(f_u))
    return TunableFilter.from_zpk("K", zeros, poles, 1.0 / mag)


def _h_initial(order: int, f_b: float, rng, jitter: float, zeros_at_origin: int) -> TunableFilter:
    w = 2 * np.pi * f_b
    poles = []
    for i in range(order // 2):
        wp = w * np.exp(jitter * rng.standard_normal()) * (1.6**i)
        poles += [complex(-0.7 * wp, 0.714 * wp), complex(-0.7 * wp, -0.714 * wp)]
    if order % 2:
        poles.append(-w * np.exp(jitter * rng.standard_normal()) * 0.8)
    return TunableFilter.blend_from_poles(poles, zeros_at_origin=zeros_at_origin)


#: The random starts' unity-gain frequencies are drawn from 2 Hz to this (log-uniform).  With the high-frequency
#: rule (closed loop <= 2x the open loop above 10 Hz) a loop crossing at 20-30 Hz injects the blended noise
#: above 10 Hz, and its screen ended infeasible (OmniSens, 30 starts: 21 of them).
F_U_MAX_HZ = 12.0


def initial_filters(gp: GeneralizedPlant, orders: Orders, rng, start_index: int,
                    f_u_max_hz: float = F_U_MAX_HZ) -> list[TunableFilter]:
    """Start 0: the nominal polynomial-blending design; others: random perturbations of it, their unity-gain
    frequencies drawn from 2 Hz to ``f_u_max_hz``."""
    from offline_opt.models.noise_models import NoiseModels

    models = NoiseModels(gp.config)
    nominal = start_index == 0
    jitter = 0.0 if nominal else 0.5
    p_theta = lambda f: gp.blocks["p_theta"].freqresp([f])[0, 0, 0]
    p_x = lambda f: gp.blocks["p_x"].freqresp([f])[0, 0, 0]
    f_ut = 2.0 if nominal else float(np.exp(rng.uniform(np.log(2.0), np.log(f_u_max_hz))))
    # The x loop's boost anywhere below 0.3 Hz: the good designs need their gain in the microseism
    # (0.1-0.5 Hz), which a boost below 0.05 Hz rarely reached (OmniSens, 8 starts: 244 against 1 164).
    f_ux = 2.0 if nominal else float(np.exp(rng.uniform(np.log(2.0), np.log(f_u_max_hz))))
    f_lo = 0.01 if nominal else float(np.exp(rng.uniform(np.log(0.002), np.log(0.3))))
    m_t = max(1, orders.H_theta // 2) if nominal else int(rng.integers(1, orders.H_theta + 1))
    m_x = max(1, orders.H_x // 2) if nominal else int(rng.integers(1, orders.H_x + 1))
    return [
        _h_initial(orders.H_theta, blend_frequency(models, "theta"), rng, jitter, m_t),
        _k_initial(orders.K_theta, f_ut, f_lo, p_theta, rng, jitter),
        _h_initial(orders.H_x, blend_frequency(models, "x"), rng, jitter, m_x),
        _k_initial(orders.K_x, f_ux, f_lo, p_x, rng, jitter),
    ]


def raised_filters(filters: list[TunableFilter], name: str, pole_rad_s: float | None = None,
                   residue: float = 0.0) -> list[TunableFilter]:
    """``filters`` (contract order, objective.FILTER_NAMES) with ``name``'s order one higher: one more real
    mode, at ``pole_rad_s`` (default: the geometric mean of the filter's pole frequencies) with ``residue``
    (0: the same response, so the same closed loop and cost)."""
    out = [copy.deepcopy(f) for f in filters]
    i = FILTER_NAMES.index(name)
    if pole_rad_s is None:
        pole_rad_s = float(np.exp(np.mean(np.log(out[i].pole_frequencies_rad_s()))))
    out[i] = out[i].with_added_real_mode(pole_rad_s, residue)
    return out


def continuation_starts(filters: list[TunableFilter], name: str, starts: int, rng) -> list[list[TunableFilter]]:
    """Order continuation: the warm starts of a raise of ``name`` from a design of the lower order.

    Start 0 is the design itself with the added mode's residue at 0 (its cost exactly); the others perturb
    it: the added pole anywhere from a tenth to ten times the filter's pole frequencies, a small residue, and
    every other parameter moved by 2 % of its scale (seeded by ``rng``).
    """
    i = FILTER_NAMES.index(name)
    freqs = filters[i].pole_frequencies_rad_s()
    out = [raised_filters(filters, name)]
    for _ in range(starts - 1):
        pole = float(np.exp(rng.uniform(np.log(freqs.min() / 10), np.log(freqs.max() * 10))))
        moved = raised_filters(filters, name, pole, residue=0.05 * float(rng.standard_normal()))
        for flt in moved:
            flt.params = flt.params + 0.02 * rng.standard_normal(flt.params.size) * np.maximum(np.abs(flt.params), 1.0)
        out.append(moved)
    return out


@dataclasses.dataclass
class StartResult:
    index: int
    theta: np.ndarray
    h2_sq_grid: float
    h2_sq: float  #: exact
    hinf_theta: float  #: exact
    abscissa: float
    feasible: bool
    nit: int
    nfev: int
    message: str
    wall_s: float
    discrete_radius: float = float("nan")  #: spectral radius of the sampled loop (nan: not checked)
    #: the start's own filters with ``theta`` set: their structure (how many zeros at the origin, real or
    #: complex poles) is drawn per start, so theta means nothing on another start's templates
    filters: list | None = None
    #: max |1 / (1 + K p)| of the theta and the x loop on the design grid (design plant, with its delay)
    sensitivity_peaks: tuple = (float("nan"), float("nan"))
    #: how often the exact H-infinity peak was added to the constraint grid
    peak_refinements: int = 0
    #: the start was among the best of the screen and ran on (:func:`synthesise`)
    polished: bool = False
    #: the worst closed/open band RMS of the high-frequency rule on the design grid (nan: no rule)
    hf_ratio: float = float("nan")
    lf_ratio: float = float("nan")  #: the same of the low-frequency rule (nan: no rule)
    h2_method: str = ""  #: how h2_sq was scored (DesignProblem.exact)
    unstable_start: bool = False  #: the local search began on an unstable loop (every seeded draw was)

    @property
    def cost(self) -> float:
        return float(np.sqrt(self.h2_sq)) if np.isfinite(self.h2_sq) else float("inf")


#: The grid's H-infinity bound sits this fraction below gamma: the exact peak lies a little above the
#: grid's maximum (it falls between grid points).
GRID_BOUND_ROOM = 0.99
#: When the exact peak still exceeds gamma after its frequency joined the grid, the grid bound is lowered by
#: the ratio gamma / peak and this further fraction.
TIGHTEN_ROOM = 0.98
#: Peak refinements after the first local search (each adds the exact peak's neighbourhood to the grid).
PEAK_REFINEMENTS = 3
#: The stability constraint in units of 1e-3 rad/s: abscissae of order 1e-4 rad/s are then of order one for
#: SLSQP, like the other constraints.
MARGIN_UNIT = 1e-3


class _Evaluations:
    """The problem's grid, stability and sensitivity evaluations, remembered for the latest few iterates.

    SLSQP asks for a value and its gradient in separate calls at the same point; each kind of evaluation is
    kept per (theta, grid size): the grid grows with peak refinement, and what it gives changes with it.
    """

    def __init__(self, problem: DesignProblem, keep: int = 8):
        self.problem, self.keep = problem, keep
        self._memo: dict = {}

    def _get(self, kind: str, th, compute):
        key = (kind, th.tobytes(), self.problem.f.size)
        if key not in self._memo:
            if len(self._memo) >= 3 * self.keep:
                self._memo.clear()
            self._memo[key] = compute(th)
        return self._memo[key]

    def grid(self, th):
        """(J, dJ, c, dc) of DesignProblem.grid."""
        return self._get("grid", th, self.problem.grid)

    def loops(self, th):
        """Each loop's damped abscissa and its Jacobian."""
        return self._get("loops", th, self.problem.loop_abscissae_and_jacobian)

    def sensitivity(self, th):
        return self._get("sens", th, self.problem.sensitivity)

    def high_frequency(self, th):
        """(g, dg) of the high-frequency rule (DesignProblem.rule_constraint)."""
        return self._get("hf", th, self.problem.rule_constraint)

    def low_frequency(self, th):
        """(g, dg) of the low-frequency rule."""
        return self._get("lf", th, lambda t: self.problem.rule_constraint(t, "lf"))

    def abscissa(self, th) -> float:
        return float(np.max(self.loops(th)[0]))


class _LocalSearch:
    """One start: SLSQP on the grid problem, re-scored exactly, the H-infinity grid refined at the exact peak.

    Works on its own copy of the problem: peak refinement grows the constraint grid of that copy only.
    """

    def __init__(self, problem: DesignProblem, theta0: np.ndarray, max_iter: int):
        self.problem = copy.copy(problem)
        self.theta = theta0.copy()
        self.max_iter = max_iter
        self.evals = _Evaluations(self.problem)
        self.gamma_grid = problem.gamma * GRID_BOUND_ROOM
        self.J0 = max(self.problem.grid(self.theta, grad=False)[0], 1e-300)  # the cost's scale for SLSQP
        self.nit = self.nfev = 0
        self.message = ""

    def _violation(self, th, scale: float) -> float:
        """How far an iterate is outside the grid constraints (0: inside)."""
        c = self.evals.grid(th)[2]
        violation = max(float(np.max(c)) * scale - 1.0, 0.0)
        if self.problem.max_sensitivity > 0:
            violation = max(violation, -float(np.min(self.evals.sensitivity(th)[0])))
        if self.problem.hf_ratio > 0:
            violation = max(violation, -float(np.min(self.evals.high_frequency(th)[0])))
        if self.problem.lf_ratio > 0:
            violation = max(violation, -float(np.min(self.evals.low_frequency(th)[0])))
        return violation

    def _constraints(self, scale: float) -> list[dict]:
        e, prob = self.evals, self.problem
        out = [{"type": "ineq", "fun": lambda th: 1.0 - scale * e.grid(th)[2], "jac": lambda th: -scale * e.grid(th)[3]},
               {"type": "ineq", "fun": lambda th: -(e.loops(th)[0] + prob.margin) / MARGIN_UNIT,
                "jac": lambda th: -e.loops(th)[1] / MARGIN_UNIT}]
        if prob.max_sensitivity > 0:
            out.append({"type": "ineq", "fun": lambda th: e.sensitivity(th)[0], "jac": lambda th: e.sensitivity(th)[1]})
        if prob.hf_ratio > 0:
            out.append({"type": "ineq", "fun": lambda th: e.high_frequency(th)[0], "jac": lambda th: e.high_frequency(th)[1]})
        if prob.lf_ratio > 0:
            out.append({"type": "ineq", "fun": lambda th: e.low_frequency(th)[0], "jac": lambda th: e.low_frequency(th)[1]})
        return out

    def _log_cost(self, th):
        """ln(J / J0) and its gradient: a cost that spans decades between a start and a good design stays well
        scaled for SLSQP's quasi-Newton model and its ftol all the way down (J / J0 shrank to 1e-4 and stalled)."""
        J, dJ = self.evals.grid(th)[:2]
        if not J > 0:
            return np.inf, np.zeros_like(th)
        return float(np.log(J / self.J0)), dJ / J

    def _round(self) -> None:
        """One SLSQP run from self.theta; keeps the best stable iterate it visited, ranked by (violation, cost)
        (SLSQP may end, or wander, outside the feasible set)."""
        scale = (self.problem.gamma / self.gamma_grid) ** 2
        best = {"key": (np.inf, np.inf), "theta": self.theta.copy()}

        def track(th):
            key = (self._violation(th, scale), self.evals.grid(th)[0])
            if key < best["key"] and self.evals.abscissa(th) < -self.problem.margin:
                best.update(key=key, theta=th.copy())

        track(self.theta)
        res = scipy.optimize.minimize(self._log_cost, self.theta, jac=True,
            method="SLSQP", bounds=self.problem.bounds(), constraints=self._constraints(scale),
            options={"maxiter": self.max_iter, "ftol": 1e-9}, callback=track)
        self.nit += int(res.nit)
        self.nfev += int(res.nfev)
        self.message = str(res.message)
        if np.all(np.isfinite(res.x)):
            track(res.x)
        self.theta = best["theta"]

    def _refine_at_peak(self, exact, refinement: int) -> None:
        """The grid missed the exact peak: add it (and its neighbourhood) to the constraint grid; from the
        second miss on, also lower the grid bound by the ratio."""
        fp = exact.z1_peak_hz
        if np.isfinite(fp) and fp > 0:
            self.problem.add_constraint_frequencies(fp * np.exp(np.linspace(-0.02, 0.02, 9)))
        if refinement >= 1:
            self.gamma_grid = self.gamma_grid * self.problem.gamma / exact.z1_peak * TIGHTEN_ROOM

    def run(self, index: int) -> StartResult:
        t0 = time.perf_counter()
        prob = self.problem
        refinements = 0
        for refinement in range(PEAK_REFINEMENTS + 1):
            self._round()
            exact = prob.exact(self.theta)
            if exact.abscissa >= -prob.margin or not np.isfinite(exact.z1_peak) or exact.z1_peak <= prob.gamma:
                break
            self._refine_at_peak(exact, refinement)
            refinements += 1
        theta = self.theta
        J_grid = prob.grid(theta, grad=False)[0]
        peaks = prob.sensitivity_peaks(theta)
        hf = float(np.max(prob.rule_ratios(theta, "hf"))) if prob.hf_ratio > 0 else float("nan")
        lf = float(np.max(prob.rule_ratios(theta, "lf"))) if prob.lf_ratio > 0 else float("nan")
        feasible = bool(exact.abscissa < -prob.margin and exact.z1_peak <= prob.gamma * (1 + 1e-6)
                        and np.isfinite(exact.h2_sq) and exact.h2_sq > 0 and np.all(np.isfinite(theta))
                        and (prob.max_sensitivity == 0 or max(peaks) <= prob.max_sensitivity * (1 + 1e-3))
                        and (prob.hf_ratio == 0 or hf <= prob.hf_ratio * (1 + 1e-3))
                        and (prob.lf_ratio == 0 or lf <= prob.lf_ratio * (1 + 1e-3)))
        return StartResult(index, theta, J_grid, exact.h2_sq, exact.z1_peak, exact.abscissa, feasible, self.nit,
                           self.nfev, self.message, time.perf_counter() - t0, sensitivity_peaks=peaks,
                           peak_refinements=refinements, hf_ratio=hf, lf_ratio=lf, h2_method=exact.h2_method)


def optimise_start(problem: DesignProblem, theta0: np.ndarray, index: int, max_iter: int = 100) -> StartResult:
    """One local optimisation (SLSQP) from theta0, re-scored exactly.

    Constraints: |T_z1(j w_k)|^2 <= gamma_grid^2 on every grid frequency, each loop's damped spectral
    abscissa below -margin (gradient from eigenvalue perturbation theory; the other closed-loop poles do not
    depend on the parameters: see DesignProblem.loop_matrix), and the loops' sensitivity bound.  If the exact
    H-infinity norm then exceeds gamma, the peak's frequency joins the constraint grid (and, from the second
    time, the grid bound is tightened by the ratio) and the start continues from where it stopped, at most
    PEAK_REFINEMENTS times.  ``problem`` itself is not changed.
    """
    return _LocalSearch(problem, theta0, max_iter).run(index)


# -- parallel driver ------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(gp, orders, gamma, constraints, max_iter, seed, sampled=None, warm=None):
    _WORKER.update(gp=gp, orders=orders, gamma=gamma, constraints=constraints, max_iter=max_iter, seed=seed,
                   sampled=sampled, warm=warm)


def problem_for(gp, gamma: float, constraints: Constraints, filters) -> DesignProblem:
    """The design problem of a start: these filters on the optimiser's grid."""
    return DesignProblem(gp, filters, gamma, f_grid=design_grid(), constraints=constraints)


def _run_start(task) -> StartResult:
    """One start: ``task`` is its index (drawn filters, the full iterations) or (index, max_iter, filters):
    a screen (filters None: drawn) or a polish (the screen's filters, taken as they are)."""
    w = _WORKER
    index, max_iter, given = (task, w["max_iter"], None) if isinstance(task, (int, np.integer)) else task
    rng = np.random.default_rng([w["seed"], index])
    warm = w.get("warm") or []
    if given is None and index < len(warm):  # a given start (order continuation): taken as it is
        given = warm[index]
    if given is not None:
        problem = problem_for(w["gp"], w["gamma"], w["constraints"], copy.deepcopy(given))
    else:
        # Random starts are drawn until the closed loop is stable (at most 50 draws, all seeded); a start
        # whose 50 draws were all unstable goes on from the last one, and says so (unstable_start).
        for _ in range(50):
            filters = initial_filters(w["gp"], w["orders"], rng, index)
            problem = problem_for(w["gp"], w["gamma"], w["constraints"], filters)
            if problem.abscissa(problem.pack()) < -problem.margin or index == 0:
                break
    unstable_start = bool(problem.abscissa(problem.pack()) >= -problem.margin)
    result = optimise_start(problem, problem.pack(), index, max_iter)
    result = dataclasses.replace(result, unstable_start=unstable_start)
    for flt, th in zip(problem.filters, problem.split(result.theta)):
        flt.params = th
    result = dataclasses.replace(result, filters=problem.filters)
    if result.feasible and w.get("sampled") is not None:
        # A start only counts if its filters also hold the loop when sampled at the node rate.
        from .discrete import discrete_check

        check_gp, fs = w["sampled"]
        radius = discrete_check(check_gp, [flt.ss().real() for flt in problem.filters], fs,
                                margins=False)["spectral_radius"]
        coupled = coupled_radius(check_gp, problem.filters, fs) if radius < 1.0 else float("nan")
        result = dataclasses.replace(result, discrete_radius=max(radius, coupled) if np.isfinite(coupled) else radius,
                                     feasible=bool(radius < 1.0 and coupled < COUPLED_RESOLUTION))
    return result


#: The coupled check's eigenvalues are good to ~1e-7 near z = 1 (its slow poles: the tilt regularisation,
#: the filters' lowest corners, time constants beyond 1000 s); a radius below 1 + 1e-6 (an e-fold time
#: longer than 1e6 samples) is taken as held.  The continuous and loop-by-loop checks cover those poles.
COUPLED_RESOLUTION = 1.0 + 1.0e-6


def coupled_radius(gp, filters, fs: float) -> float:
    """Spectral radius of the node graph's sampled loop on the coupled ISI (sim_model.sampled_graph_poles)."""
    from offline_opt.plant.sampled_graph import sampled_graph_poles

    from .objective import si_sos

    return float(np.max(np.abs(sampled_graph_poles(gp.config, si_sos(gp, filters, fs), fs))))


@dataclasses.dataclass
class SynthesisResult:
    orders: Orders
    gamma: float
    best: StartResult | None
    starts: list[StartResult]
    filters: list[TunableFilter]  #: the best start's filters (start 0's initial ones if none is feasible)
    wall_s: float
    #: the restarts around the best start (:func:`restart_filters`); ``best`` may be one of them
    restarts: list[StartResult] = dataclasses.field(default_factory=list)


#: Restarts around the best polished start: its parameters moved by this fraction of their scale, then a full
#: local search.  SLSQP ends where its iteration limit or a constraint's kink stops it; a perturbed restart
#: from there finds the lower neighbouring stationary points (basin hopping, Wales and Doye 1997).
RESTART_SPREAD = 0.03


def restart_filters(filters: list[TunableFilter], rng, spread: float = RESTART_SPREAD) -> list[TunableFilter]:
    """A copy of ``filters`` with every parameter moved by ``spread`` times max(|p|, 1), seeded by ``rng``."""
    out = [copy.deepcopy(f) for f in filters]
    for flt in out:
        flt.params = flt.params + spread * rng.standard_normal(flt.params.size) * np.maximum(np.abs(flt.params), 1.0)
    return out


#: Iterations of every start's screen; only the best few (:func:`polish_count`) then run on to ``max_iter``.
#: Measured (OmniSens, 30 starts): after 25 iterations the best screens are within 0.4 % of where 150 more
#: take them, while a start's full 100 iterations cost four times its screen.
SCREEN_ITER = 25


def polish_count(starts: int) -> int:
    """How many of ``starts`` screened starts are polished: a fifth, at least two (30 -> 6, 4 -> 2)."""
    return min(starts, max(2, -(-starts // 5)))


#: A screened start within this fraction of every bound (H-infinity, sensitivity, the high-frequency rule), stable
#: and stable when sampled-checkable, ranks with the feasible ones for the polish: a screen of 25 iterations
#: often ends just outside a bound next to the best cost, while feasible screens can be poor (OmniSens, 30
#: starts on an AVX2 machine: seven near-feasible screens at 167-171 against feasible ones at 264-35 161).
NEAR_FEASIBLE = 0.10


def _near_feasible(r: StartResult, constraints: Constraints | None, gamma: float | None) -> bool:
    if r.feasible:
        return True
    if constraints is None or gamma is None or not (np.isfinite(r.h2_sq) and r.abscissa < -constraints.stability_margin):
        return False
    if np.isfinite(r.discrete_radius) and r.discrete_radius >= 1.0:
        return False  # unstable when sampled: no polish of the continuous problem repairs that reliably
    room = 1 + NEAR_FEASIBLE
    return bool(r.hinf_theta <= gamma * room
                and (constraints.max_sensitivity == 0 or max(r.sensitivity_peaks) <= constraints.max_sensitivity * room)
                and (constraints.hf_ratio == 0 or not np.isfinite(r.hf_ratio) or r.hf_ratio <= constraints.hf_ratio * room)
                and (constraints.lf_ratio == 0 or not np.isfinite(r.lf_ratio) or r.lf_ratio <= constraints.lf_ratio * room))


def _rank(r: StartResult, constraints: Constraints | None = None, gamma: float | None = None) -> tuple:
    """Feasible or near-feasible first (NEAR_FEASIBLE), then by cost, then by index: on results alone."""
    return (not _near_feasible(r, constraints, gamma), r.h2_sq if np.isfinite(r.h2_sq) else np.inf, r.index)


def _merged(screen: StartResult, polish: StartResult) -> StartResult:
    """The polished start, with the screen's iterations and time counted; the screen if it stayed better."""
    better = polish.feasible and (not screen.feasible or polish.h2_sq <= screen.h2_sq)
    kept = polish if better or not screen.feasible else screen
    return dataclasses.replace(kept, nit=screen.nit + polish.nit, nfev=screen.nfev + polish.nfev,
                               wall_s=screen.wall_s + polish.wall_s,
                               peak_refinements=screen.peak_refinements + polish.peak_refinements, polished=True)


def synthesise(gp: GeneralizedPlant, orders: Orders, gamma: float, starts: int = 30, jobs: int = 1,
               seed: int = 0, constraints: Constraints = Constraints(stability_margin=3e-4), max_iter: int = 100,
               progress=None, sampled: tuple[GeneralizedPlant, float] | None = None,
               warm: list[list[TunableFilter]] | None = None, scheduler: str | None = None,
               screen_iter: int | None = SCREEN_ITER, polish: int | None = None,
               restarts: int | None = None) -> SynthesisResult:
    """Run ``starts`` seeded local optimisations on ``jobs`` processes (or, with ``scheduler``, as tasks of a
    Dask cluster: :mod:`backends`); keep the best feasible one.  The same seed gives the same result on any.

    ``constraints``: what every start must hold (usually ``Constraints.of(cfg.synthesis)``).
    ``sampled = (plant, fs)``: a start is feasible only if its filters also
    keep ``plant`` stable when sampled at fs with a one-sample delay.
    ``warm``: the first len(warm) starts begin from these filters (contract order, of ``orders``) instead
    of drawn ones (:func:`continuation_starts`).

    Screen, then polish (HIFOO's short runs from every start, then the best few run on): every start
    first runs ``screen_iter`` iterations and is scored exactly and checked; the ``polish`` best of them
    (default :func:`polish_count`; ranked by feasibility, then cost, then index, so on results alone and
    never on timing) go on from there for ``max_iter`` more.  ``screen_iter=None``, or a screen as long as
    ``max_iter``, or ``polish >= starts``: every start runs ``max_iter`` at once.
    """
    t0 = time.perf_counter()
    for filters in warm or []:
        got = Orders(**{name: flt.order for name, flt in zip(FILTER_NAMES, filters)})
        if got != orders:
            raise ValueError(f"a warm start has orders {got}, the synthesis {orders}")
    from .backends import run_tasks

    polish = polish_count(starts) if polish is None else int(polish)
    screened = screen_iter is not None and screen_iter < max_iter and 0 <= polish < starts
    args = (gp, orders, gamma, constraints, max_iter, seed, sampled, warm)
    tasks = [(i, int(screen_iter), None) for i in range(starts)] if screened else list(range(starts))
    results: list[StartResult] = run_tasks(_init_worker, args, _run_start, tasks, jobs=jobs,
                                           scheduler=scheduler, progress=progress)
    results.sort(key=lambda r: r.index)
    if screened and polish > 0:
        chosen = sorted(results, key=lambda r: _rank(r, constraints, gamma))[:polish]
        polished = run_tasks(_init_worker, args, _run_start, [(r.index, max_iter, r.filters) for r in chosen],
                             jobs=min(jobs, polish), scheduler=scheduler)
        by_index = {r.index: r for r in polished}
        results = [_merged(r, by_index[r.index]) if r.index in by_index else r for r in results]
    feasible = [r for r in results if r.feasible]
    best = min(feasible, key=lambda r: r.h2_sq) if feasible else None
    restarts = polish if restarts is None else int(restarts)
    restarted: list[StartResult] = []
    if best is not None and restarts > 0 and screened:
        # seeded by (seed, starts + j): independent of the number of jobs, and of any other start's
        tasks = [(starts + j, max_iter, restart_filters(best.filters, np.random.default_rng([seed, starts + j])))
                 for j in range(restarts)]
        restarted = sorted(run_tasks(_init_worker, args, _run_start, tasks, jobs=min(jobs, restarts),
                                     scheduler=scheduler), key=lambda r: r.index)
        better = [r for r in restarted if r.feasible and r.h2_sq < best.h2_sq]
        if better:
            best = min(better, key=lambda r: r.h2_sq)
    filters = best.filters if best is not None else initial_filters(gp, orders, np.random.default_rng([seed, 0]), 0)
    return SynthesisResult(orders, gamma, best, results, filters, time.perf_counter() - t0, restarts=restarted)
