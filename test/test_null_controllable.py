"""The rate-aware proof of infeasibility (issue 31: the upper end of the physical limit's edge).

- The flap's linear program (:func:`~aeroelastic_sim.null_controllable.held_flap_supremum`) against a closed form:
  a real unstable first-order mode with a rate limit, whose best flap is the fastest ramp to the bound; and
  against brute force: no admissible flap history, held over steps or continuous, exceeds the bound.
- The rate-aware support is at most the rate-free one and tends to it as the rate limit grows.
- Where a bounded trajectory exists (30 m/s under 100 deg/s: ``aeroelastic limit`` computes 1.4215 deg; 44.5 m/s
  without a rate limit: 1.5595 deg) no proof may claim infeasibility.
- The pitch's reachable set (the spring's part): random admissible flaps on the simulator stay inside it.
- The upper bounds reached (the whole 45 deg band proved): 46.8 m/s without a rate limit, 36.1 m/s under
  100 deg/s (0.1 m/s grid), and ``aeroelastic limit`` says infeasible under the rate limit with a reason naming it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aeroelastic_control.cli.main import main
from aeroelastic_control.report.edge_table import proved_infeasible
from aeroelastic_control.simulation.scenario import load_scenario
from aeroelastic_control.studies.physical_limit import infeasible_result, problem_from_scenario
from aeroelastic_sim.model import AeroelasticPlant
from aeroelastic_sim.null_controllable import (FINE, LP_SAFETY, REACH_STEP, TAIL, PitchReach, held_flap_supremum,
                                               pitch_bound_proof, rate_limited_flap_support)
from aeroelastic_sim.simulator import Simulator

ENVELOPE = "config/scenarios/envelope_u30_regulator.yaml"  # 5 deg, reference 0, |flap| <= 15 deg, 10 s
M, R, DT = math.radians(15.0), math.radians(100.0), 0.01


def _cells(a: complex, lam: complex, h: float, n: int) -> np.ndarray:
    """The cell integrals of ``Re(a exp(-lam s))`` by a fine Simpson rule (independent of the module's closed form)."""
    out = np.empty(n)
    for k in range(n):
        s = np.linspace(k * h, (k + 1) * h, 21)
        f = (a * np.exp(-lam * s)).real
        out[k] = (h / 60.0) * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum())
    return out


def test_a_real_mode_with_a_rate_limit_has_the_closed_form_of_the_fastest_ramp():
    # z' = sigma z + u: the kernel exp(-sigma s) is positive, so the best admissible flap is the pointwise largest,
    # the fastest ramp to the bound. Held over steps: u_k = min(r dt (k + 1), M); continuous: min(r s, M), whose
    # integral is r (1 - exp(-sigma M / r)) / sigma^2 in closed form.
    sigma = 8.8
    horizon = TAIL / sigma
    n = math.ceil(horizon / DT)
    kernel = _cells(1.0, sigma, DT, n)
    ramp = np.minimum(R * DT * (np.arange(n) + 1), M)
    held = held_flap_supremum(kernel, M, R * DT)
    assert abs(held - kernel @ ramp) <= 2 * LP_SAFETY * held  # the LP's optimum is the ramp's value
    continuous = R * (1.0 - math.exp(-sigma * M / R)) / sigma ** 2
    tail = M * math.exp(-TAIL) / sigma
    assert held > continuous  # the held ramp is a step ahead of the continuous one (u_0 = r dt from t = 0)
    bound = rate_limited_flap_support(1.0, complex(sigma, 0.0), M, R, DT, 1.0 / sigma)
    # An upper bound of both classes, and not a loose one: the continuous class's slack is r h / 2 * int|k|.
    slack = 0.5 * R * DT / FINE / sigma
    assert max(held, continuous) <= bound <= max(held, continuous + slack) + tail + 1e-5 * continuous
    # Without the rate limit the sup is M / sigma: the rate limit takes a third of it off here.
    assert bound < 0.7 * M / sigma


def _random_held(rng, n: int, dt: float) -> np.ndarray:
    """An admissible held flap: random steps within the rate, clipped to the bound (clipping moves no step
    further than it was), some of them bang-bang in the rate."""
    steps = rng.uniform(-1.0, 1.0, n) if rng.random() < 0.5 else np.sign(np.sin(np.arange(n) * rng.uniform(0.05, 0.5)
                                                                                + rng.uniform(0, 6)))
    u, prev = np.empty(n), 0.0
    for k in range(n):
        prev = u[k] = float(np.clip(prev + steps[k] * R * dt, -M, M))
    return u


def test_no_admissible_flap_history_exceeds_the_bound_on_an_oscillating_mode():
    # The unstable pair of the 30 m/s plant (lambda = 8.82 +- 13.46 i) in eight directions: 300 random admissible
    # flaps held over 10 ms steps, and 100 continuous ones (the same, linearly interpolated: |u'| <= r) integrated
    # on a 0.1 ms grid, each against the kernel over [0, T]; none above the bound. The LP's optimum is itself
    # attained, so the largest of them comes close (within 25 %: random histories are far from bang-bang).
    rng = np.random.default_rng(31)
    lam = complex(8.82, 13.46)
    horizon = TAIL / lam.real
    n = math.ceil(horizon / DT)
    fine = np.arange(0.0, n * DT, 1e-4)
    for c in np.exp(1j * np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)):
        a = complex(np.conj(c) * (0.3 - 0.7j))
        k_fine = (a * np.exp(-lam * fine)).real
        abs_integral = float(np.sum(np.abs(k_fine)) * 1e-4) * 1.001 + abs(a) * math.exp(-TAIL) / lam.real
        bound = rate_limited_flap_support(a, lam, M, R, DT, abs_integral)
        kernel = _cells(a, lam, DT, n)
        held = [kernel @ _random_held(rng, n, DT) for _ in range(300)]
        continuous = []
        for _ in range(100):
            nodes = np.concatenate([[0.0], _random_held(rng, n, DT)])
            u = np.interp(fine, np.arange(n + 1) * DT, nodes)
            continuous.append(float(np.sum(k_fine * u) * 1e-4))
        assert max(held + continuous) <= bound
        assert max(held) >= 0.75 * held_flap_supremum(kernel, M, R * DT)
        assert bound <= M * abs_integral


def test_the_rate_aware_proof_is_weaker_than_none_and_tends_to_the_rate_free_one():
    plant = AeroelasticPlant(44.0, load_scenario(ENVELOPE).plant.params)
    x0 = np.array(load_scenario(ENVELOPE).initial_state)
    free = pitch_bound_proof(plant, x0, M)
    limited = pitch_bound_proof(plant, x0, M, flap_rate_limit=R)
    fast = pitch_bound_proof(plant, x0, M, flap_rate_limit=1e4)
    # Fewer flap histories: a wider band proved (45 against 10.6 deg); a rate limit of 1e4 rad/s: the same band.
    assert limited.pitch_bound_deg > free.pitch_bound_deg + 10.0
    assert abs(fast.pitch_bound_deg - free.pitch_bound_deg) <= 0.1
    assert limited.flap_rate_limit_deg_s == 100.0 and free.flap_rate_limit_deg_s is None
    # The held LP without an effective rate limit is the rate-free bang-bang sum M sum |K_k|.
    kernel = _cells(0.3 - 0.7j, complex(15.5, 12.05), DT, 80)
    assert abs(held_flap_supremum(kernel, M, 2.0 * M) - M * np.abs(kernel).sum()) <= 1e-5 * M * np.abs(kernel).sum()


@pytest.mark.parametrize("sets, peak_deg", [(["plant.flap_rate_limit_deg_s=100"], 8.7497),
                                            (["plant.airspeed=44.5"], 11.8379)])
def test_no_proof_where_a_bounded_trajectory_exists(sets, peak_deg):
    # 30 m/s under 100 deg/s: the limit is 1.4215 deg, its optimum swings to 8.7497 deg; 44.5 m/s: 1.5595 deg, to
    # 11.8379 deg (both measured with limit_of_scenario at this commit; test_limit_edge re-runs the first). No
    # infeasibility, and no band proved as wide as a bounded trajectory's swing: a proof there would be false.
    # (The proved bands, 7.1 and 10.9 deg, show why "twice the initial pitch" was no proof of infeasibility.)
    problem = problem_from_scenario(load_scenario(ENVELOPE, sets))
    assert infeasible_result(problem) is None
    proof = pitch_bound_proof(problem.plant, problem.x0, M, flap_rate_limit=problem.limits.flap_rate_limit)
    assert proof is None or proof.pitch_bound_deg < peak_deg


@pytest.mark.parametrize("airspeed, rate", [(30.0, R), (44.5, None)])
def test_random_admissible_flaps_stay_inside_the_pitch_reach(airspeed, rate):
    # The pitch's bounds per 0.25 ms cell (band 45 deg) against the simulator flown with admissible flaps (held
    # over 0.25 ms cells, within the rate limit: bang-bang at random switching times, or the flap held at one bound)
    # as long as they stay in the band: none outside (their RK4 step is 0.25 ms: far below the bounds' slack).
    rng = np.random.default_rng(7)
    scenario = load_scenario(ENVELOPE, [f"plant.airspeed={airspeed}"])
    plant, x0 = AeroelasticPlant(airspeed, scenario.plant.params), np.array(scenario.initial_state)
    lam = max(np.linalg.eigvals(plant.A), key=lambda z: z.real)
    low, high = PitchReach.of(plant, x0, TAIL / lam.real, M, rate, DT, 0.0).pitch_bounds(math.radians(45.0))
    step = (rate or 1e9) * REACH_STEP
    for trial in range(8):
        sim, u, period = Simulator(plant, dt=REACH_STEP, substeps=1, initial_state=x0), 0.0, rng.uniform(0.02, 0.3)
        for k in range(min(low.size, 1600)):
            target = M * (np.sign(math.sin(2 * math.pi * k * REACH_STEP / period + trial)) if trial > 1 else
                          (1.0 if trial == 0 else -1.0))
            u = float(np.clip(target, u - step, u + step))
            before = sim.state[1]
            sim.step(u)
            if max(abs(before), abs(sim.state[1])) > math.radians(45.0):
                break
            assert low[k] - 1e-9 <= min(before, sim.state[1]) and max(before, sim.state[1]) <= high[k] + 1e-9


@pytest.mark.parametrize("rate, proved", [(None, 46.8), (100.0, 36.1)])
def test_the_upper_bounds_of_the_edge(rate, proved):
    # The report's bracket high ends (0.1 m/s grid): proved there, not 0.1 m/s below.
    assert proved_infeasible(round(proved - 0.1, 9), proved, rate) == proved


def test_limit_under_the_rate_limit_says_infeasible_and_names_it(capsys):
    code = main(["limit", ENVELOPE, "--set", "plant.airspeed=38", "--set", "plant.flap_rate_limit_deg_s=100",
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["status"] == "infeasible" and out["limit_pitch_rmse_deg"] is None
    assert "|flap rate| <= 100 deg/s" in out["infeasible_reason"] and "under the rate limit" in out["infeasible_reason"]
