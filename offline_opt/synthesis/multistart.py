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
    """Where the inertial sensor's noise crosses below the displacement sensor's (Hz), searched from 1 mHz.

    OmniSens' inertial sensors are the quieter down to 10 uHz (no crossing): its blends then begin at 1 mHz,
    where x's ratio comes nearest to 1 (0.62); its design blends x at 0.1 mHz and theta at 0.7 mHz.
    """
    f = np.logspace(-3, 2, 500)
    ratio = models.asd(loop, "sens", f) / models.asd(loop, "disp", f)
    below = np.nonzero(ratio < 1)[0]
    return float(f[below[0]]) if below.size else 1.0


def _k_initial(order: int, f_u: float, f_lo: float, plant_resp, rng, jitter: float,
               low_poles: int = 1) -> TunableFilter:
    """Lead-lag loop shape: boost below f_lo, zeros at f_u/4, roll-off from 4 f_u; |K p| = 1 at f_u.

    Against the unit-inertia plant (slope -2 above the platform modes) this
    crosses over with slope -1 and about 40 degrees of phase margin.  ``low_poles`` 2 (order >= 4) puts a
    second pole in the boost, a decade above the first at most, and a third zero below f_u to keep the
    slope at the crossover: the shape of the good OmniSens basin (K_x's poles at 0.12 and 0.5 Hz), which
    a draw with one low pole reached from no start (its second real pole began at 4 f_u).
    """
    w = 2 * np.pi
    spread = lambda: float(np.exp(jitter * rng.standard_normal()))
    low_poles = 2 if low_poles == 2 and order >= 4 else 1
    n_zeros = min(low_poles + 1, order - 1)
    zeros = [-w * f_u / 4 * spread() for _ in range(n_zeros)]
    poles = [-w * f_lo * spread()]
    if low_poles == 2:
        poles.append(-w * f_lo * float(np.exp(rng.uniform(0.0, np.log(10.0)))))
    rest = order - low_poles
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
    # half the draws boost the x loop with two low poles (_k_initial)
    low_x = 1 if nominal else int(rng.integers(1, 3))
    return [
        _h_initial(orders.H_theta, blend_frequency(models, "theta"), rng, jitter, m_t),
        _k_initial(orders.K_theta, f_ut, f_lo, p_theta, rng, jitter),
        _h_initial(orders.H_x, blend_frequency(models, "x"), rng, jitter, m_x),
        _k_initial(orders.K_x, f_ux, f_lo, p_x, rng, jitter, low_poles=low_x),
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
    #: where the start began: "given" (a warm start), "drawn" (seeded random filters) or "hop" (around the
    #: best design of the starts before it: :func:`hop_filters`)
    origin: str = ""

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
#: The search holds the high- and low-frequency rules this fraction inside their bound.  A local search stopped
#: by its iteration limit ends a little outside a bound it sits on (hops around the OmniSens design: 2.003
#: and 2.009 against 2), and the bag reads a band 2-3 % above the design plant: with 1 % of room the designs
#: held 1.98 and their bags read 2.02 (OmniSens, 63.5-80 Hz) and 2.04 (BRS-T360, 25.2-31.7 Hz), 2026-12-18.
RULE_ROOM = 0.96
#: The same for max_sensitivity (hops ended at 3.01 against 3, outside the check's 0.1 %).
SENSITIVITY_ROOM = 0.995
RULE_ROOM_LOG = 2 * np.log(RULE_ROOM)  #: the rules' room as a shift of their constraint (a log of a squared ratio)
SENSITIVITY_ROOM_LOG = 2 * np.log(SENSITIVITY_ROOM)
#: SLSQP works on u = (theta - theta_start) / STEP_SCALE.  Its first quasi-Newton model is the identity, so
#: its first steps are of order one in what it works on; in theta itself (log-frequencies, gains) that moved a
#: root by a factor e and sent a screen out of the stable set or into another basin.  OmniSens, 30 starts,
#: seed 0, 1 % of room: feasible 27/30 in 28.4 s of synthesis with the scale, 22/30 in 42.7 s without.
STEP_SCALE = 0.1
#: A local search ranks its iterates by (violation, cost), with a violation up to this counted as none.  A design
#: that SLSQP ended on a bound held with its room sits on it to SLSQP's own tolerance: polishing the best
#: omnisens_chain design (23.87, high-frequency rule 1.920) read a violation of 2.8e-7 at its start, so the first
#: iterate strictly inside won, at 15x the cost (93.3).  1e-5 (a log of a squared ratio, or a relative excess of
#: the grid bound) is far inside every room and check.
VIOLATION_TOLERANCE = 1e-5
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

    def __init__(self, problem: DesignProblem, theta0: np.ndarray, max_iter: int, refinements: int = PEAK_REFINEMENTS):
        self.refinements = refinements
        self.problem = copy.copy(problem)
        self.theta = theta0.copy()
        self.max_iter = max_iter
        self.evals = _Evaluations(self.problem)
        self.gamma_grid = problem.gamma * GRID_BOUND_ROOM
        self.J0 = max(self.problem.grid(self.theta, grad=False)[0], 1e-300)  # the cost's scale for SLSQP
        self.nit = self.nfev = 0
        self.message = ""

    def _violation(self, th, scale: float) -> float:
        """How far an iterate is outside the grid constraints as the search holds them, with their rooms (0:
        inside, or outside by no more than VIOLATION_TOLERANCE)."""
        c = self.evals.grid(th)[2]
        violation = max(float(np.max(c)) * scale - 1.0, 0.0)
        if self.problem.max_sensitivity > 0:
            violation = max(violation, -float(np.min(self.evals.sensitivity(th)[0])) - SENSITIVITY_ROOM_LOG)
        if self.problem.hf_ratio > 0:
            violation = max(violation, -float(np.min(self.evals.high_frequency(th)[0])) - RULE_ROOM_LOG)
        if self.problem.lf_ratio > 0:
            violation = max(violation, -float(np.min(self.evals.low_frequency(th)[0])) - RULE_ROOM_LOG)
        return violation if violation > VIOLATION_TOLERANCE else 0.0

    def _constraints(self, scale: float) -> list[dict]:
        e, prob = self.evals, self.problem
        out = [{"type": "ineq", "fun": lambda th: 1.0 - scale * e.grid(th)[2], "jac": lambda th: -scale * e.grid(th)[3]},
               {"type": "ineq", "fun": lambda th: -(e.loops(th)[0] + prob.margin) / MARGIN_UNIT,
                "jac": lambda th: -e.loops(th)[1] / MARGIN_UNIT}]
        # the bounds are held a room inside (each g is the log of a squared ratio to its bound: a shift)
        if prob.max_sensitivity > 0:
            out.append({"type": "ineq", "fun": lambda th: e.sensitivity(th)[0] + SENSITIVITY_ROOM_LOG,
                        "jac": lambda th: e.sensitivity(th)[1]})
        if prob.hf_ratio > 0:
            out.append({"type": "ineq", "fun": lambda th: e.high_frequency(th)[0] + RULE_ROOM_LOG,
                        "jac": lambda th: e.high_frequency(th)[1]})
        if prob.lf_ratio > 0:
            out.append({"type": "ineq", "fun": lambda th: e.low_frequency(th)[0] + RULE_ROOM_LOG,
                        "jac": lambda th: e.low_frequency(th)[1]})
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
        origin = self.theta.copy()

        def at(u):
            return origin + STEP_SCALE * u

        def cost(u):
            value, grad = self._log_cost(at(u))
            return value, grad * STEP_SCALE

        def scaled(con):
            return {"type": con["type"], "fun": lambda u: con["fun"](at(u)),
                    "jac": lambda u: con["jac"](at(u)) * STEP_SCALE}

        bounds = [(None if lo is None else (lo - th0) / STEP_SCALE, None if hi is None else (hi - th0) / STEP_SCALE)
                  for (lo, hi), th0 in zip(self.problem.bounds(), origin)]
        res = scipy.optimize.minimize(cost, np.zeros_like(origin), jac=True, method="SLSQP", bounds=bounds,
            constraints=[scaled(con) for con in self._constraints(scale)],
            options={"maxiter": self.max_iter, "ftol": 1e-9}, callback=lambda u: track(at(u)))
        self.nit += int(res.nit)
        self.nfev += int(res.nfev)
        self.message = str(res.message)
        if np.all(np.isfinite(res.x)):
            track(at(res.x))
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
        for refinement in range(self.refinements + 1):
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


def optimise_start(problem: DesignProblem, theta0: np.ndarray, index: int, max_iter: int = 100,
                   refinements: int = PEAK_REFINEMENTS) -> StartResult:
    """One local optimisation (SLSQP) from theta0, re-scored exactly.

    Constraints: |T_z1(j w_k)|^2 <= gamma_grid^2 on every grid frequency, each loop's damped spectral
    abscissa below -margin (gradient from eigenvalue perturbation theory; the other closed-loop poles do not
    depend on the parameters: see DesignProblem.loop_matrix), and the loops' sensitivity bound.  If the exact
    H-infinity norm then exceeds gamma, the peak's frequency joins the constraint grid (and, from the second
    time, the grid bound is tightened by the ratio) and the start continues from where it stopped, at most
    ``refinements`` times (a screen: none).  ``problem`` itself is not changed.
    """
    return _LocalSearch(problem, theta0, max_iter, refinements).run(index)


# -- parallel driver ------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(gp, orders, gamma, constraints, max_iter, seed, sampled=None, warm=None):
    _WORKER.update(gp=gp, orders=orders, gamma=gamma, constraints=constraints, max_iter=max_iter, seed=seed,
                   sampled=sampled, warm=warm)


def problem_for(gp, gamma: float, constraints: Constraints, filters) -> DesignProblem:
    """The design problem of a start: these filters on the optimiser's grid."""
    return DesignProblem(gp, filters, gamma, f_grid=design_grid(), constraints=constraints)


def _run_start(task) -> StartResult:
    """One start: ``task`` is its index (drawn filters, the full iterations) or (index, max_iter, filters[,
    origin]): a screen (filters None: drawn; no peak refinement), a polish (the screen's filters, taken as they
    are) or a hop (:func:`hop_filters`)."""
    w = _WORKER
    index, max_iter, given = (task, w["max_iter"], None) if isinstance(task, (int, np.integer)) else task[:3]
    origin = task[3] if not isinstance(task, (int, np.integer)) and len(task) > 3 else ""
    # A screen only ranks: the peak refinements that make a start feasible are the polish's.  A screen far
    # outside the bound spent up to four rounds on them (OmniSens, 30 starts: 80 s on one screen, 713 > 10).
    screen = given is None and max_iter < w["max_iter"]
    rng = np.random.default_rng([w["seed"], index])
    warm = w.get("warm") or []
    if given is None and index < len(warm):  # a given start (order continuation): taken as it is
        given = warm[index]
    origin = origin or ("drawn" if given is None else "given")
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
    result = optimise_start(problem, problem.pack(), index, max_iter, 0 if screen else PEAK_REFINEMENTS)
    result = dataclasses.replace(result, unstable_start=unstable_start, origin=origin)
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
    #: every start in index order: the explorers (warm and drawn) first, then the hops (``origin`` "hop")
    starts: list[StartResult]
    filters: list[TunableFilter]  #: the best start's filters (start 0's initial ones if none is feasible)
    wall_s: float

    @property
    def hops(self) -> list[StartResult]:
        """The starts that hopped around the best (:func:`hop_filters`)."""
        return [r for r in self.starts if r.origin == "hop"]


#: Hops around the best design: each pole, zero and gain of a loop filter, and each pole of a blend, moved by
#: this factor in log (5 %), then a local search of HOP_ITER iterations.  SLSQP ends where its iteration limit or a constraint's
#: kink stops it; a hop from there finds the lower neighbouring stationary points (basin hopping, Wales and
#: Doye 1997).  Moves of the modal parameters themselves left every OmniSens hop unstable (0 of 20 stable at
#: 1 %: the modal residues of K_x cancel), moves of the roots keep the loop shape.
HOP_SPREAD = 0.05
#: Iterations of a hop (at most max_iter): it begins next to a polished design.  OmniSens, 6 hops at 3 %: 50
#: iterations ended where 100 did in 5 of 6, the sixth within 0.03 %, in 0.77 of the time.
HOP_ITER = 50
#: Seeded draws of a hop until its loop is stable (the last is taken if none is, and the start says so).
HOP_DRAWS = 20


def perturbed_filters(filters: list[TunableFilter], rng, spread: float = HOP_SPREAD) -> list[TunableFilter]:
    """A copy of ``filters`` with the loop filters' poles, zeros and gain, and the blends' poles, each scaled
    by exp(spread N(0, 1)) (a complex pair as one, its damping kept); seeded by ``rng``.

    >>> k = TunableFilter.from_zpk("K", [-1.0], [-2.0, -30.0], 5.0)
    >>> (moved,) = perturbed_filters([k], np.random.default_rng(0), 0.0)
    >>> bool(np.allclose(moved.response(moved.params, [0.1, 10.0]), k.response(k.params, [0.1, 10.0])))
    True
    """
    out = []
    for flt in filters:
        if flt.kind == "H":
            # H = 1 - L~/L~(0): moving L~'s poles keeps H(0) = 0 and H(inf) = 1 by construction
            th = flt.params.copy()
            i = 0
            for _ in range(flt.n_real):
                th[i] += spread * rng.standard_normal()
                i += 2
            for _ in range(flt.n_pairs):
                th[i:i + 2] += spread * rng.standard_normal()
                i += 4
            out.append(TunableFilter(flt.kind, flt.n_real, flt.n_pairs, flt.kappa, th))
            continue
        zeros, poles, gain = flt.zpk()
        out.append(TunableFilter.from_zpk("K", _scaled_roots(zeros, rng, spread), _scaled_roots(poles, rng, spread),
                                          float(gain) * float(np.exp(spread * rng.standard_normal()))))
    return out


def _scaled_roots(roots, rng, spread: float) -> np.ndarray:
    """Each real root, and each complex pair together, scaled by exp(spread N(0, 1))."""
    roots = np.asarray(roots, dtype=complex)
    out = roots.copy()
    done: set[int] = set()
    for j, r in enumerate(roots):
        if j in done:
            continue
        factor = float(np.exp(spread * rng.standard_normal()))
        out[j] = factor * r
        done.add(j)
        rest = [k for k in range(roots.size) if k not in done]
        if abs(r.imag) > 1e-9 * abs(r) and rest:
            mate = min(rest, key=lambda k: abs(roots[k] - np.conj(r)))
            out[mate] = np.conj(out[j])
            done.add(mate)
    return out


def hop_filters(gp: GeneralizedPlant, gamma: float, constraints: Constraints, centre: list[TunableFilter], rng,
                spread: float = HOP_SPREAD, draws: int = HOP_DRAWS) -> list[TunableFilter]:
    """A hop's start: :func:`perturbed_filters` of ``centre``, drawn (seeded by ``rng``) until the closed loop
    holds its stability margin, else until it is stable, at most ``draws`` times (else the last draw)."""
    candidates = []
    for _ in range(draws):
        filters = perturbed_filters(centre, rng, spread)
        problem = problem_for(gp, gamma, constraints, filters)
        abscissa = problem.abscissa(problem.pack())
        if abscissa < -problem.margin:
            return filters
        candidates.append((abscissa, filters))
    stable = [c for c in candidates if c[0] < 0]
    return (stable[0] if stable else candidates[-1])[1]


def explore_count(starts: int) -> int:
    """How many of ``starts`` explore (the warm start and seeded draws; screened, the best polished); the others
    hop around the best (:func:`hop_filters`): a third, at least two (1 -> 1, 4 -> 2, 30 -> 10)."""
    return min(starts, max(2, -(-starts // 3)))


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
               hops: int | None = None) -> SynthesisResult:
    """Run ``starts`` seeded local optimisations on ``jobs`` processes (or, with ``scheduler``, as tasks of a
    Dask cluster: :mod:`backends`); keep the best feasible one.  The same seed gives the same result on any.

    ``constraints``: what every start must hold (usually ``Constraints.of(cfg.synthesis)``).
    ``sampled = (plant, fs)``: a start is feasible only if its filters also
    keep ``plant`` stable when sampled at fs with a one-sample delay.
    ``warm``: the first len(warm) starts begin from these filters (contract order, of ``orders``) instead
    of drawn ones (:func:`continuation_starts`).

    Explore, then hop.  The first ``starts - hops`` starts explore (default :func:`explore_count`): the warm
    starts and seeded draws.  Screen, then polish (HIFOO's short runs from every start, then the best few run
    on): every explorer first runs ``screen_iter`` iterations and is scored exactly and checked; the ``polish``
    best of them (default :func:`polish_count`; ranked by feasibility, then cost, then index, so on results
    alone and never on timing) go on from there for ``max_iter`` more.  ``screen_iter=None``, or a screen as
    long as ``max_iter``, or ``polish`` >= the explorers: every explorer runs ``max_iter`` at once.  The other
    ``hops`` starts hop around the best design found before them (:func:`hop_filters`, HOP_ITER each), in
    two waves when there are four or more (the second around the best after the first), so the waves do not
    depend on ``jobs``.
    """
    t0 = time.perf_counter()
    for filters in warm or []:
        got = Orders(**{name: flt.order for name, flt in zip(FILTER_NAMES, filters)})
        if got != orders:
            raise ValueError(f"a warm start has orders {got}, the synthesis {orders}")
    from .backends import run_tasks

    hops = starts - explore_count(starts) if hops is None else min(int(hops), starts - 1)
    explorers = starts - hops
    polish = polish_count(explorers) if polish is None else int(polish)
    screened = screen_iter is not None and screen_iter < max_iter and 0 <= polish < explorers
    args = (gp, orders, gamma, constraints, max_iter, seed, sampled, warm)
    tasks = [(i, int(screen_iter), None) for i in range(explorers)] if screened else list(range(explorers))
    results: list[StartResult] = run_tasks(_init_worker, args, _run_start, tasks, jobs=jobs,
                                           scheduler=scheduler, progress=progress)
    results.sort(key=lambda r: r.index)
    if screened and polish > 0:
        chosen = sorted(results, key=lambda r: _rank(r, constraints, gamma))[:polish]
        polished = run_tasks(_init_worker, args, _run_start,
                             [(r.index, max_iter, r.filters, r.origin) for r in chosen],
                             jobs=min(jobs, polish), scheduler=scheduler)
        by_index = {r.index: r for r in polished}
        results = [_merged(r, by_index[r.index]) if r.index in by_index else r for r in results]
    waves = [hops] if hops < 4 else [-(-hops // 2), hops // 2]
    for size in waves:
        if size <= 0:
            continue
        # around the best feasible design so far, else the best-ranked one (a hop may make it feasible)
        centre = min(results, key=lambda r: _rank(r, constraints, gamma))
        first = len(results)
        # seeded by (seed, index): independent of the number of jobs, and of any other start's
        tasks = [(i, min(HOP_ITER, max_iter), hop_filters(gp, gamma, constraints, centre.filters, np.random.default_rng([seed, i])),
                  "hop") for i in range(first, first + size)]
        results += sorted(run_tasks(_init_worker, args, _run_start, tasks, jobs=min(jobs, size),
                                    scheduler=scheduler, progress=progress), key=lambda r: r.index)
    feasible = [r for r in results if r.feasible]
    best = min(feasible, key=lambda r: r.h2_sq) if feasible else None
    filters = best.filters if best is not None else initial_filters(gp, orders, np.random.default_rng([seed, 0]), 0)
    return SynthesisResult(orders, gamma, best, results, filters, time.perf_counter() - t0)
