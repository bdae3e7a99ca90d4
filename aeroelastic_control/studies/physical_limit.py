"""The physical limit of a case: whole-run optimal control of the exact plant.

The best pitch RMSE any controller could reach on a deterministic case is the
minimum, over every admissible flap sequence ``u_0 .. u_{N-1}`` (one value held
over each step, as the simulator applies it), of the run's own metric

    J(u) = sum_{k=0..N} (alpha_k(u) - r_k)^2,    RMSE = sqrt(J / (N + 1)),

subject to the plant's nonlinear dynamics (the simulator's RK4 step) and the
actuator's limits ``|u_k| <= flap_limit`` and ``|u_k - u_{k-1}| <= rate * dt``
(``u_{-1} = 0``, the flap at rest, as the actuator starts). No controller
structure, no horizon, no model error: a controller that reaches it is as good
as the flap allows.

Method (:func:`solve_limit`): sequential quadratic programming, Gauss-Newton
on the residuals with a Levenberg-Marquardt damping of the step. At each
iteration the trajectory of the current flap is simulated exactly, the RK4
step is differentiated exactly (its tangent, stage by stage, batched over the
steps), and the QP in the step and the state deviations (multiple-shooting
form: sparse, banded) is solved by OSQP with the box and rate constraints. The
trial runs along the step are stabilised, as in iLQR: the planned flap plus an
LQR correction ``-K (x_k - planned x_k)``, applied through the actuator's limits
(above the flutter speed an open-loop step leaves its linearisation along the
unstable mode). A step is kept only when the exactly simulated cost falls;
otherwise the damping grows and the QP is solved again. Starts: the better of zero flap and an LQR run (a
closed-loop start: where the open loop is a bounded limit cycle, as on the unsteady plant at 16 m/s, zero flap is
far from the optimum and the iteration from it crawled for more than 10 minutes), or where both diverge under a
rate limit the rate-free optimum tracked by the LQR; :func:`limit_of_scenario` falls back to a run of the
scenario's own controller, then to a run of an MPC on the exact plant's own order-2 Volterra expansion
(:func:`model_mpc_scenario`: 29 m/s under 100 deg/s, where the others diverge), then to multiple shooting, which
needs no start (:func:`shooting_limit`, :mod:`aeroelastic_control.studies.limit_shooting`: 30 m/s under 100 deg/s,
where that MPC diverges too, 1.4215 deg in about 10 s), and first
tries a proof that no flap history holds the wing (:func:`infeasible_result`: the status ``infeasible``, 48 m/s
from 5 deg). ``LimitSettings.time_limit_s`` bounds the iterations' wall time. The RMSE returned is that of
the simulator run of the returned flap sequence, so it is a metric of a real run, not of the
model the QP used.

On the unsteady plant (``plant.aerodynamics: wagner``) the state of the runs, the tangent and the QP is the
simulator's whole state: the four mechanical states and the aerodynamic lag states (docs/plant.md).

The cost is not convex (the pitch spring is nonlinear), so the result is a
local optimum from its start; on the shipped cases it agrees with
independent whole-run optimisations to well within 0.5 % (``test/test_physical_limit.py``).

Flap-rate limits are rows ``u_k - u_{k-1}`` of the same QP (an earlier version placed them on rows of the
dynamics block, so that the QP's step broke the rates and the projection onto them undid it: that, not the
method, made the iteration crawl). The command is ``aeroelastic limit`` (:mod:`aeroelastic_control.cli.limit`);
the exact run, the tangent and the QP are in :mod:`aeroelastic_control.studies.limit_transcription`, the edge (the highest
airspeed with a limit) in :mod:`aeroelastic_control.studies.limit_edge`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from aeroelastic_control.core.actuator import ActuatorLimits, limit_flap
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.studies.limit_shooting import multiple_shooting
from aeroelastic_control.studies.limit_transcription import (_StepQP, _admissible, _simulator, simulate,  # noqa: F401
                                                     step_jacobians)
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario
from aeroelastic_sim.metrics import control_effort_deg, pitch_rmse_deg
from aeroelastic_sim.model import AeroelasticPlant
from aeroelastic_sim.null_controllable import pitch_bound_proof
from aeroelastic_sim.unsteady import UnsteadyPlant, plant_lags
from lqr_baseline.design import QMax, bryson_weights, lqr_discretised

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


MAX_STEPS = 100_000
"""Most steps (``duration / plant.dt``) of a case whose limit is computed. The QP of each iteration has 5
variables, 5 constraints (6 under a rate limit) and 25 (27) constraint nonzeros per step, and OSQP's
factorisation of it and the batched RK4 tangent (``step_jacobians``) take about 7 kB of memory per step, measured
as the peak resident size of one iteration: 0.19 GB at 1e4 steps, 0.34 GB at 3e4, 0.81 GB at 1e5, of which about
0.13 GB is the interpreter and its libraries (before this bound 1e6 steps grew past 5 GB, and under a 4 GB
address-space limit OSQP's set-up crashed at 5e5). At the bound (1000 s at the usual 10 ms step) that is 0.8 GB,
which an ordinary machine has; one QP solve there took 72 s on this project's 2-core machine, so the whole limit
takes a quarter of an hour or more: the longest anyone would wait for it. The shipped cases have at most 6500."""


def check_size(steps: int, dt: float, duration: float, states: int = 4) -> None:
    """:class:`ConfigError` naming ``duration`` when a case has more than :data:`MAX_STEPS` steps (fewer on a plant
    of more than 4 ``states``: the same memory, :func:`max_steps`): checked before anything of its size is
    allocated."""
    bound = max_steps(states)
    if steps > bound:
        variables = states + 1
        raise ConfigError(f"duration: {duration:g} s is {steps} steps of plant.dt = {dt:g} s; the physical limit is "
                          f"computed over at most {bound} steps (its QP holds {variables} variables, up to "
                          f"{variables + 1} constraints and {variables * variables + 2} constraint nonzeros per "
                          f"step: about {7 * variables * variables // 25} kB of memory a step)")


def max_steps(states: int) -> int:
    """Most steps of a case on a plant of ``states`` states: :data:`MAX_STEPS` on the quasi-steady plant's four,
    scaled by the square of the QP's variables per step (the tangents and the factorisation grow so) on the
    unsteady plant's eight (30,864 steps)."""
    return MAX_STEPS * 25 // ((states + 1) ** 2)


@dataclass(frozen=True)
class LimitSettings:
    """How hard :func:`solve_limit` works."""

    max_iterations: int = 60
    """Most accepted and rejected sequential-QP iterations together."""
    tolerance: float = 1e-7
    """Stop when an accepted step lowers the cost J by less than this fraction of it."""
    rmse_floor_deg: float = 1e-6
    """Stop once the pitch RMSE is below this, deg (a case the flap cancels entirely, as a gust it knows
    ahead can be: the relative test would never end)."""
    damping: float = 1e-4
    """Initial Levenberg-Marquardt weight on the squared flap step, rad^-2 in units of J (rad^2)."""
    osqp_eps: float = 1e-7
    """OSQP's absolute and relative tolerances for each QP."""
    time_limit_s: float | None = None
    """Stop (not converged) once the iterations have taken this long, s; None: no bound."""

    def __post_init__(self) -> None:
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) or \
                self.max_iterations < 1:
            raise ConfigError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}")
        for name in ("tolerance", "rmse_floor_deg", "damping", "osqp_eps"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be finite and > 0, got {value!r}")
        limit = self.time_limit_s
        if limit is not None and not (isinstance(limit, (int, float)) and math.isfinite(limit) and limit > 0):
            raise ConfigError(f"time_limit_s must be finite and > 0 or None, got {limit!r}")


@dataclass(frozen=True)
class LimitProblem:
    """A deterministic case: the plant, where it starts, the reference, the actuator limits.

    Attributes
    ----------
    plant:
        The exact plant (airspeed and parameters): the quasi-steady one, or the unsteady one, whose lag states
        (:mod:`aeroelastic_sim.unsteady`) are then states of the tangent and of the QP like the four mechanical
        ones (:attr:`states`), starting from steady flow at ``x0`` as the simulator's do.
    x0:
        SI initial state ``[h, alpha, hdot, alphadot]``.
    reference:
        Pitch reference at each sample 0..N, rad, shape (N + 1,).
    dt:
        Step, s.
    limits:
        The actuator's flap and rate limits.
    substeps:
        RK4 sub-steps per step (the simulator's: raised to the plant's ``min_substeps``, as the simulator does).
    disturbance:
        The known vertical gust over the run (a gust signal of :mod:`aeroelastic_sim.gust`: its
        ``step_values(k, offsets)`` in m/s at the RK4 stage times), or None for still air. The optimum then
        knows the whole gust ahead: the limit of any controller, previewing or not.
    """

    plant: AeroelasticPlant | UnsteadyPlant
    x0: np.ndarray
    reference: np.ndarray
    dt: float
    limits: ActuatorLimits
    substeps: int = 4
    disturbance: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "substeps", max(self.substeps, getattr(self.plant, "min_substeps", 1)))

    @property
    def steps(self) -> int:
        return int(self.reference.size - 1)

    @property
    def states(self) -> int:
        """States of the plant: the four mechanical ones and its lag states (none on the quasi-steady plant)."""
        return 4 + plant_lags(self.plant)


@dataclass(frozen=True)
class LimitResult:
    """The optimal flap sequence and what it achieves on the exact plant."""

    flap: np.ndarray
    """Flap over each step, rad, shape (N,)."""
    states: np.ndarray
    """States of the simulator run of ``flap``, shape (N + 1, :attr:`LimitProblem.states`), SI: the four
    mechanical ones, then the lag states of the unsteady plant (m/s)."""
    pitch_rmse_deg: float
    control_effort_deg: float
    iterations: int
    """Sequential-QP iterations (accepted and rejected)."""
    converged: bool
    """The last accepted step lowered the cost by less than the tolerance, or the RMSE is below its floor."""
    wall_s: float
    infeasible: str = ""
    """Why no flap history holds the wing (a proof: :func:`infeasible_result`), or "" for a computed limit."""

    @property
    def status(self) -> str:
        """``optimal`` (converged), ``not_converged`` (the figure is an upper bound) or ``infeasible``."""
        return "infeasible" if self.infeasible else ("optimal" if self.converged else "not_converged")

    def to_json(self) -> dict:
        infeasible = bool(self.infeasible)
        return {"limit_pitch_rmse_deg": None if infeasible else self.pitch_rmse_deg,
                "control_effort_deg": None if infeasible else self.control_effort_deg,
                "iterations": self.iterations, "converged": self.converged, "wall_s": self.wall_s,
                "flap_deg": [math.degrees(v) for v in self.flap], "status": self.status,
                "infeasible_reason": self.infeasible or None}


PROOF_BAND_DEG = 45.0
"""The band a proof of infeasibility must cover, deg: no bounded trajectory within it (the quasi-steady model's range)."""


def infeasible_result(problem: LimitProblem, wall_s: float = 0.0) -> LimitResult | None:
    """The result ``infeasible`` when :func:`aeroelastic_sim.null_controllable.pitch_bound_proof` proves that no
    flap history keeps the pitch within its whole band (:data:`PROOF_BAND_DEG`, the quasi-steady model's range) with
    the state bounded, on the quasi-steady plant in still air (the proof's model); else None. (It asked twice the
    initial pitch once; a bounded optimum may swing further: 11.8 deg from 5 at 44.5 m/s, where the sharpened proof
    covers 10.9 deg.) Under a rate limit the proof is the rate-aware one (the flap from 0, held over each step as
    the simulator applies it, or continuous); its reason names the rate limit."""
    if not isinstance(problem.plant, AeroelasticPlant) or problem.disturbance is not None:
        return None
    proof = pitch_bound_proof(problem.plant, problem.x0, problem.limits.flap_limit, PROOF_BAND_DEG,
                              flap_rate_limit=problem.limits.flap_rate_limit, dt=problem.dt)
    if proof is None or proof.pitch_bound_deg < PROOF_BAND_DEG:
        return None
    nan = float("nan")
    return LimitResult(np.zeros(0), np.zeros((0, problem.states)), nan, nan, 0, False, wall_s,
                       proof.reason(math.degrees(problem.limits.flap_limit)))


def problem_from_scenario(scenario: Scenario) -> LimitProblem:
    """The deterministic case a scenario describes: its plant, initial state, reference and actuator limits
    and its known gust (its controllers play no part), on the plant the simulator integrates (quasi-steady or
    unsteady, ``plant.aerodynamics``). An airspeed profile is refused (the limit is computed at one airspeed), and
    so are a servo lag and a delay (the limit is that of the ideal actuator)."""
    if scenario.plant.airspeed_profile is not None and not scenario.plant.airspeed_profile.constant:
        raise ConfigError("plant.airspeed: the physical limit is computed at one airspeed, not along a profile")
    for key in ("flap_lag_s", "flap_delay_steps"):
        if getattr(scenario.plant, key, 0):
            raise ConfigError(f"plant.{key}: the physical limit is computed for the ideal actuator (flap and rate "
                              "limits only), not through a servo lag or delay")
    dt = scenario.plant.dt
    plant = scenario.plant.simulated_plant
    check_size(scenario.steps, dt, scenario.duration, 4 + plant_lags(plant))
    reference = np.array([scenario.reference_at(k * dt) for k in range(scenario.steps + 1)])
    gust = getattr(scenario, "gust_signal", lambda: None)()
    return LimitProblem(plant, np.array(scenario.initial_state, dtype=float), reference, dt,
                        scenario.plant.limits, disturbance=gust)


# ---------------------------------------------------------------------------- the loop
def solve_limit(problem: LimitProblem, settings: LimitSettings = LimitSettings(), *,
                progress: Progress = _quiet, initial_flap: np.ndarray | None = None) -> LimitResult:
    """The whole-run optimal flap sequence of ``problem`` (module docstring) and its metrics.

    ``initial_flap`` (rad, shape (N,)) is the start, moved onto the actuator's limits; by default the better of
    zero flap and an LQR run, or where both diverge the starts of :func:`_start`. :class:`NoStartError` when
    every start diverges.
    """
    t0 = time.perf_counter()
    flap, states = _start(problem, initial_flap, progress, settings)
    return iterate(problem, flap, states, settings, progress, t0)


def iterate(problem: LimitProblem, flap: np.ndarray, states: np.ndarray, settings: LimitSettings = LimitSettings(),
            progress: Progress = _quiet, t0: float | None = None) -> LimitResult:
    """The sequential-QP iterations from the admissible ``flap`` and its run ``states`` (:func:`simulate`)."""
    t0 = time.perf_counter() if t0 is None else t0
    cost = _cost(problem, states)
    damping = settings.damping
    qp = _StepQP(problem, settings.osqp_eps, progress)
    gain_matrix = _feedback_gain(problem)
    converged = False
    iterations = 0
    while iterations < settings.max_iterations:
        if settings.time_limit_s is not None and time.perf_counter() - t0 > settings.time_limit_s:
            progress(f"  time limit {settings.time_limit_s:g} s reached after {iterations} iterations")
            break
        iterations += 1
        Ak, Bk = step_jacobians(problem, states, flap)
        step = qp.solve(flap, states[:, 1] - problem.reference, Ak, Bk, damping)
        if step is None:
            damping *= 10.0
            continue
        trial, trial_states, trial_cost = _line_search(problem, flap, states, step, cost, gain_matrix)
        if trial is None:
            damping *= 10.0
            progress(f"  iteration {iterations}: no descent along the step, damping {damping:.1e}")
            if damping > 1e6:
                converged = True  # no descent left at any step length: a (local) optimum
                break
            continue
        gain = (cost - trial_cost) / cost
        flap, states, cost = trial, trial_states, trial_cost
        damping = max(damping / 3.0, 1e-12)
        progress(f"  iteration {iterations}: RMSE {_rmse(problem, cost):.6f} deg")
        if gain < settings.tolerance or _rmse(problem, cost) < settings.rmse_floor_deg:
            converged = True
            break
    return LimitResult(flap, states, pitch_rmse_deg(states[:, 1], problem.reference), control_effort_deg(flap),
                       iterations, converged, time.perf_counter() - t0)


def _bounded(states: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(states)) and np.max(np.abs(states[:, 1])) < START_PITCH_BOUND)


def _start(problem: LimitProblem, initial_flap: np.ndarray | None, progress: Progress,
           settings: LimitSettings = LimitSettings()) -> tuple[np.ndarray, np.ndarray]:
    """The first flap sequence and its run: ``initial_flap``; else the better (lower cost) of zero flap and an
    LQR run about zero (:func:`_feedback_rollout`: the closed-loop start, where the open loop is a limit cycle or
    diverges); where both diverge under a flap-rate limit, the rate-free optimum tracked by the LQR through the
    rate limit."""
    if initial_flap is not None:
        flap = _admissible(problem, np.array(initial_flap, dtype=float))
        return flap, simulate(problem, flap)
    candidates = []
    zero = np.zeros(problem.steps)
    try:
        states = simulate(problem, zero)
        if _bounded(states):
            candidates.append((zero, states))
    except RuntimeError:
        pass
    gain = _feedback_gain(problem)
    try:
        run = _feedback_rollout(problem, zero, np.zeros((problem.steps + 1, problem.states)), gain)
        if _bounded(run[1]):
            candidates.append(run)
    except RuntimeError:
        pass
    if candidates:
        return min(candidates, key=lambda c: _cost(problem, c[1]))
    if problem.limits.flap_rate_limit is None:
        raise NoStartError("no admissible start: zero flap and an LQR run diverge")
    progress("  the LQR run diverges under the rate limit: starting from the rate-free optimum")
    free = replace(problem, limits=ActuatorLimits(problem.limits.flap_limit, None))
    optimum = solve_limit(free, settings, progress=progress)
    try:
        return _feedback_rollout(problem, optimum.flap, optimum.states, gain)
    except RuntimeError:
        raise NoStartError("no admissible start: zero flap, an LQR run and the rate-free optimum tracked by it "
                           "all diverge") from None


class NoStartError(RuntimeError):
    """Every start :func:`solve_limit` tries diverges (far above the flutter speed, under tight limits); give it
    ``initial_flap`` (e.g. a controller's run: :func:`limit_of_scenario`)."""


def limit_of_scenario(scenario: Scenario, settings: LimitSettings = LimitSettings(), *,
                      progress: Progress = _quiet) -> LimitResult:
    """The limit of a scenario's case (:func:`problem_from_scenario`); where no start of :func:`solve_limit`
    stays bounded, the applied flap of a closed-loop run in process is the start: the scenario's own active
    controller's, else that of :func:`model_mpc_scenario` (an MPC on the exact plant's own order-2 expansion); where
    those runs diverge too, :func:`shooting_limit` (multiple shooting from zero flap and zero states).
    :class:`ConfigError` (key ``plant``) when that finds no bounded run either. First, the result ``infeasible``
    where a proof says no flap history holds the wing (:func:`infeasible_result`)."""
    problem = problem_from_scenario(scenario)
    t0 = time.perf_counter()
    proved = infeasible_result(problem)
    if proved is not None:
        progress(f"  infeasible: {proved.infeasible}")
        return replace(proved, wall_s=time.perf_counter() - t0)
    try:
        return solve_limit(problem, settings, progress=progress)
    except NoStartError:
        pass
    runs = [(f"the scenario's controller {scenario.active!r}", lambda: scenario),
            ("an MPC on the exact plant's order-2 Volterra expansion", lambda: model_mpc_scenario(scenario))]
    for label, build in runs:
        progress(f"  every start diverges: starting from a run of {label}")
        flap = _closed_loop_flap(build, problem)
        if flap is not None:
            return solve_limit(problem, settings, progress=progress, initial_flap=flap)
    progress("  every run diverges: multiple shooting from zero flap and zero states")
    result = shooting_limit(problem, settings, progress)
    if result is not None:
        return replace(result, wall_s=time.perf_counter() - t0)
    raise ConfigError(f"plant: no admissible start for the physical limit: zero flap, an LQR run, the scenario's "
                      f"controller {scenario.active!r} and an MPC on the exact plant's expansion all diverge, and "
                      "multiple shooting finds no bounded run")


#: The shooting run's cost may exceed the cost of its states by this fraction of it and still count as converged
#: (the LQR's corrections of the defects' growth, 1e-6 of it at 30 m/s under 100 deg/s).
SHOOTING_RUN_TOLERANCE = 1e-4


def shooting_limit(problem: LimitProblem, settings: LimitSettings = LimitSettings(),
                   progress: Progress = _quiet) -> LimitResult | None:
    """The limit by :func:`~aeroelastic_control.studies.limit_shooting.multiple_shooting` (no start needed): its
    flaps moved onto the actuator's limits and run through the simulator, stabilised by the LQR along its states
    (:func:`_feedback_rollout`), that run reported. Converged when the shooting converged and the run's cost is
    that of its states (within :data:`SHOOTING_RUN_TOLERANCE`); None when the shooting or the run diverges."""
    t0 = time.perf_counter()
    shot = multiple_shooting(problem, settings, progress, t0)
    if shot is None:
        return None
    try:
        flap, states = _feedback_rollout(problem, _admissible(problem, shot.flap), shot.states,
                                         _feedback_gain(problem))
    except RuntimeError:  # the simulator diverged
        states = np.full((1, problem.states), np.inf)
    if not _bounded(states):
        progress("  multiple shooting: the run of its flap, moved onto the limits, diverges")
        return None
    cost, planned = _cost(problem, states), _cost(problem, shot.states)
    converged = shot.converged and cost <= (1.0 + SHOOTING_RUN_TOLERANCE) * planned
    return LimitResult(flap, states, pitch_rmse_deg(states[:, 1], problem.reference), control_effort_deg(flap),
                       shot.iterations, converged, time.perf_counter() - t0)


#: The options of :func:`model_mpc_scenario`'s controller: the envelope's edge design (docs/envelope.md: order 2,
#: horizon 0.3 s, a node at every step, re-solved every step) on the exact plant's own Volterra expansion (a start
#: for the limit, which is computed on the exact plant anyway; no model error). Under 100 deg/s from 5 deg it holds
#: the wing at 25-29 m/s, where the shipped schedule's MPC diverges from 29 m/s (29 m/s: 0.976 deg).
MODEL_MPC = {"type": "volterra_mpc", "kernels": "exact", "order": 2, "horizon": 0.3, "first_node": "free",
             "w_pitch": 100, "w_flap": 0, "terminal_cost": 1.0, "time_limit": 1.0}


def model_mpc_scenario(scenario: Scenario) -> Scenario:
    """``scenario``'s case (plant, start, reference, gust) flown by :data:`MODEL_MPC` alone, on the true state (the
    limit's case has no sensor), a node and a re-solve at every step of the plant."""
    dt = scenario.plant.dt
    doc = dict(scenario.raw, controllers={"limit_start": {**MODEL_MPC, "node_spacing": dt, "control_horizon": dt}},
               active="limit_start", switches=[])
    for key in ("fallback", "sensor", "estimator"):
        doc.pop(key, None)
    return Scenario.from_dict(doc, base_dir=scenario.base_dir, warnings=False)


def _closed_loop_flap(build: Callable[[], Scenario], problem: LimitProblem) -> np.ndarray | None:
    """The applied flap of the run in process of the scenario ``build`` makes, or None when it cannot be built
    (:class:`ConfigError`: e.g. no exact expansion of its plant), its run diverges, or the flap replayed open loop
    on the problem's simulator diverges or leaves the starts' bound: a run that is not of the problem's case (the
    edge's scenarios once left their document at 30 m/s, so that the exact MPC's start flew 30 m/s at 44 and its
    flap crashed ``aeroelastic limit --edge``), or one whose sensor or round-off the replay does not share, which
    far above the flutter speed grows apart."""
    try:
        scenario = build()
    except ConfigError:
        return None
    run = run_in_process(scenario)
    if run.interrupted:  # Ctrl-C during that run (which keeps the steps done) is the user's, not a bad start
        raise KeyboardInterrupt
    if run.diverged_at_s is not None or run.flap.size != problem.steps:
        return None
    flap = _admissible(problem, np.array(run.flap, dtype=float))
    try:
        replay = simulate(problem, flap)
    except RuntimeError:  # the simulator diverged
        return None
    return flap if _bounded(replay) else None


START_PITCH_BOUND = math.radians(60.0)
"""A zero-flap run whose |pitch| passes this (rad) is no start: its linearisation is far from any optimum."""


STEP_FRACTIONS = (1.0, 0.5, 0.25, 0.125)
"""Fractions of the QP's step tried in turn; the first that lowers the exactly simulated cost is kept (the
current and the stepped flap are both admissible, so every fraction between is too)."""


def _line_search(problem: LimitProblem, flap: np.ndarray, states: np.ndarray, step: tuple[np.ndarray, np.ndarray],
                 cost: float, gain: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None, float]:
    du, dx = step
    for fraction in STEP_FRACTIONS:
        try:
            trial, trial_states = _feedback_rollout(problem, flap + fraction * du, states + fraction * dx, gain)
        except RuntimeError:  # the trial run diverged (above the flutter speed): a shorter step
            continue
        trial_cost = _cost(problem, trial_states)
        if trial_cost < cost:
            return trial, trial_states, trial_cost
    return None, None, cost


def _feedback_gain(problem: LimitProblem) -> np.ndarray:
    """The state-feedback gain (1, n states) of the starts and the trial runs: a discrete LQR of the plant at the
    problem's airspeed with the demo's Bryson weights (method 1, R_pitch 5 deg) on the mechanical states, none on
    the lag states (on the unsteady plant: stable, so the design is solvable)."""
    Q4, R = bryson_weights(1, QMax(plunge=0.01, pitch_deg=1.0, plunge_rate=1.0, pitch_rate_deg_s=10.0), 5.0)
    Q = np.zeros((problem.states, problem.states))
    Q[:4, :4] = Q4
    return lqr_discretised(problem.plant.A, problem.plant.B, Q, R, problem.dt).K


def _feedback_rollout(problem: LimitProblem, plan_flap: np.ndarray, plan_states: np.ndarray,
                      gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The run of the planned flap corrected by ``-gain (x_k - planned x_k)`` and applied through the actuator's
    limits (a stabilised rollout, as in iLQR: on an unstable plant an open-loop step that the linearisation
    predicts well still diverges from it along the unstable mode). Returns the applied flap and the states."""
    limits = problem.limits
    sim = _simulator(problem)
    flap, states, applied = np.empty(plan_flap.size), np.empty_like(plan_states), 0.0
    states[0] = sim.state + sim.aero_state
    k_row = gain[0]
    for k in range(plan_flap.size):
        command = plan_flap[k] - float(k_row @ (states[k] - plan_states[k]))
        applied = limit_flap(command, applied, limits.flap_limit, limits.flap_rate_limit, problem.dt)
        flap[k] = applied
        sim.step(applied)
        states[k + 1] = sim.state + sim.aero_state
    return flap, states


def _cost(problem: LimitProblem, states: np.ndarray) -> float:
    err = states[:, 1] - problem.reference
    return float(err @ err)


def _rmse(problem: LimitProblem, cost: float) -> float:
    return math.degrees(math.sqrt(cost / (problem.steps + 1)))
