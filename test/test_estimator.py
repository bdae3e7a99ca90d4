"""The Kalman filter (aeroelastic_sim.estimator) and the loops it closes (LQG, MPC on the estimate).

The filter's covariance is checked against the empirical error covariance of the real simulator (the RK4
integrator, not the filter's model) on the linear plant driven by a white step-held gust, and against the
steady-state Riccati solution computed independently (scipy); the loops against the same controllers on the
true state.
"""

from __future__ import annotations

import math
import time
import os

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

from aeroelastic_control.core.paths import package_root
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_document, load_scenario
from aeroelastic_sim.estimator import HELD, NOT_STARTED, OK, EstimatorSettings, KalmanEstimator, discrete_model
from aeroelastic_sim.simulator import Simulator
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters
from aeroelastic_sim.sensor import Sensor, SensorSettings
from stack_helpers import shutdown_executor

DT = 0.01
LINEAR = AeroelasticPlant(10.0, PlantParameters().linear())  # below the flutter speed: stable in open loop
SENSOR = dict(pitch_noise_deg=0.05, plunge_noise_m=1e-4)
GUST_SIGMA = 0.5
"""m/s, the white gust of the covariance test (the filter is told exactly this)."""
SCENARIOS = os.path.join(package_root(), "config", "scenarios")
NOISY = {"pitch_noise_deg": 0.05, "plunge_noise_m": 1.0e-4, "seed": 1}


class WhiteGust:
    """A vertical gust held over each step, independent Gaussian values: white process noise through G."""

    def __init__(self, sigma: float, seed: int, n: int) -> None:
        self.values = sigma * np.random.default_rng(seed).standard_normal(n + 1)

    def at(self, t: float) -> float:
        return float(self.values[int(round(t / DT))])

    def step_values(self, k: int, offsets) -> list[float]:
        return [float(self.values[k])] * len(offsets)


def _filter(sensor: SensorSettings, **options) -> KalmanEstimator:
    return KalmanEstimator(LINEAR, DT, EstimatorSettings.from_options(options, sensor))


def _errors(seed: int, steps: int) -> tuple[np.ndarray, KalmanEstimator]:
    """Estimation errors of one run of the linear plant in a white gust, and the filter at its end."""
    sim = Simulator(LINEAR, dt=DT, initial_state=(0.0, 0.0, 0.0, 0.0))
    sim.disturbance = WhiteGust(GUST_SIGMA, 1000 + seed, steps)
    settings = SensorSettings(**SENSOR, seed=seed)
    sensor, kf = Sensor(settings), _filter(settings, process_noise_moment_n_m=0.0, process_noise_gust_m_s=GUST_SIGMA)
    errors = np.empty((steps, 4))
    for k in range(steps):
        errors[k] = kf.update(sensor.measure(sim.state)) - np.array(sim.state)
        kf.observe_applied(0.0)
        sim.step(0.0)
    return errors, kf


@pytest.fixture(scope="module")
def ten_seeds() -> tuple[np.ndarray, np.ndarray]:
    runs = [_errors(seed, 800) for seed in range(10)]
    errors = np.concatenate([e[200:] for e, _ in runs])  # after the start (P has converged by 2 s)
    return errors, runs[-1][1].covariance


def test_covariance_matches_the_empirical_one_over_10_seeds(ten_seeds) -> None:
    errors, P = ten_seeds
    empirical = errors.T @ errors / len(errors)
    assert np.all(np.abs(errors.mean(axis=0)) < 0.1 * np.sqrt(np.diag(P)))  # unbiased
    # 10 x 600 correlated samples: measured spread of the ratio per seed about 6 %, pooled about 2-3 %;
    # a wrong discretisation or noise model moves it by far more than 10 %.
    ratio = np.diag(empirical) / np.diag(P)
    assert np.all(np.abs(ratio - 1.0) < 0.10), ratio
    corr = lambda m: m[1, 3] / math.sqrt(m[1, 1] * m[3, 3])  # noqa: E731 - pitch/pitch-rate correlation
    assert corr(empirical) == pytest.approx(corr(P), abs=0.05)


def test_steady_state_covariance_is_the_riccati_solution(ten_seeds) -> None:
    _, P = ten_seeds
    A, B, G = LINEAR.A, LINEAR.B, LINEAR.G
    Ad = expm(A * DT)
    big = np.zeros((5, 5))
    big[:4, :4], big[:4, 4:] = A * DT, G * DT
    Gd = expm(big)[:4, 4]
    C = np.eye(4)[:2]
    R = np.diag([1e-8, math.radians(0.05) ** 2])
    prior = solve_discrete_are(Ad.T, C.T, np.outer(Gd, Gd) * GUST_SIGMA ** 2, R)
    posterior = prior - prior @ C.T @ np.linalg.solve(C @ prior @ C.T + R, C @ prior)
    assert np.allclose(P, posterior, rtol=1e-6, atol=1e-14)
    model = discrete_model(LINEAR, DT, EstimatorSettings())
    assert np.allclose(model.Ad, Ad, rtol=1e-12, atol=1e-14)
    assert np.allclose(model.Bd, np.linalg.solve(A, Ad - np.eye(4)) @ B.ravel(), rtol=1e-9)  # A^-1 (Ad - I) B


def test_the_model_is_the_simulators_one_step() -> None:
    """Ad x + Bd u equals a step of the RK4 simulator on the linear plant (to its truncation error)."""
    model = discrete_model(LINEAR, DT, EstimatorSettings())
    x0 = np.array([0.003, math.radians(4.0), -0.05, math.radians(30.0)])
    sim = Simulator(LINEAR, dt=DT, initial_state=x0)
    sim.step(math.radians(3.0))
    assert np.allclose(model.Ad @ x0 + model.Bd * math.radians(3.0), sim.state, rtol=1e-7, atol=1e-10)


def test_a_delay_is_predicted_through_the_flaps_applied() -> None:
    """With a 3-step delay and nearly no noise, the estimate is the current state, not the delayed one."""
    settings = SensorSettings(pitch_noise_deg=1e-6, plunge_noise_m=1e-9, delay_steps=3)
    sensor, kf = Sensor(settings), _filter(settings, process_noise_moment_n_m=1e-6)
    sim = Simulator(LINEAR, dt=DT, initial_state=(0.0, math.radians(3.0), 0.0, 0.0))
    worst, shift, pitch = 0.0, 0.0, []
    for k in range(300):
        flap = math.radians(5.0 * math.sin(0.2 * k))
        estimate = kf.update(sensor.measure(sim.state))
        pitch.append(sim.state[1])
        if k >= 100:
            worst = max(worst, abs(estimate[1] - pitch[k]))
            shift = max(shift, abs(pitch[k - 3] - pitch[k]))  # what a filter ignoring the delay would be off by
        kf.observe_applied(sim.step(flap))
    assert worst < 1e-3 * shift, (worst, shift)


def test_non_finite_measurement_holds_the_estimate_and_says_so() -> None:
    settings = SensorSettings(**SENSOR)
    kf = _filter(settings)
    nothing = kf.update((math.nan, math.nan))
    assert kf.status == NOT_STARTED and np.all(np.isnan(nothing))
    for _ in range(50):  # converged: the covariance of a corrected estimate
        kf.update((0.001, 0.05))
        kf.observe_applied(0.02)
    assert kf.status == OK
    before, spread = kf.estimate.copy(), np.diag(kf.covariance)
    model = discrete_model(LINEAR, DT, kf.settings)
    held = kf.update((0.001, math.inf))
    assert kf.status == HELD and kf.held == 2
    assert np.allclose(held, model.Ad @ before + model.Bd * 0.02, rtol=1e-12)  # the prediction, uncorrected
    assert np.all(np.diag(kf.covariance) > spread)  # uncorrected: less certain of every state
    kf.observe_applied(math.nan)  # a non-finite flap: the last finite one is kept
    kf.update((0.001, 0.05))
    assert kf.status == OK and np.all(np.isfinite(kf.estimate))


def test_set_airspeed_switches_the_model() -> None:
    settings = SensorSettings(**SENSOR)
    fast = KalmanEstimator(LINEAR.at_airspeed(14.0), DT, EstimatorSettings.from_options({}, settings))
    switched = _filter(settings)
    switched.set_airspeed(14.0)
    for kf in (fast, switched):
        for k in range(20):
            kf.update((0.0001 * k, 0.01 * math.cos(k)))
            kf.observe_applied(0.01)
    assert np.array_equal(fast.estimate, switched.estimate)
    assert not np.allclose(_filter(settings).update((0.0, 0.01)), [np.nan] * 4, equal_nan=True)


def regulator_case(name: str, **changes) -> Scenario:
    """The 12.5 m/s regulator case (u12p5_regulator_best.yaml: 5 deg, 10 s) with 0.05 deg / 0.1 mm encoders,
    flown by controller ``name`` alone: its MPC (offline solve budget, so that the runs are deterministic) or
    the demo's LQI, on the estimate (``mpc``, ``lqg``) or on the true state (``mpc_true``, ``lqr``)."""
    doc = load_document(os.path.join(SCENARIOS, "u12p5_regulator_best.yaml"))
    mpc = {**doc["controllers"]["mpc"], "time_limit": 1.0}
    lqi = load_document(os.path.join(SCENARIOS, "demo_switch.yaml"))["controllers"]["lqr"]
    controllers = {"mpc": mpc, "mpc_true": {**mpc, "state_source": True}, "lqg": dict(lqi),
                   "lqr": {**lqi, "state_source": True}}
    doc.update(controllers={name: controllers[name]}, active=name, sensor=dict(NOISY))
    doc.update(changes)
    return Scenario.from_dict(doc, base_dir=SCENARIOS)


@pytest.fixture(scope="module")
def regulator_runs() -> dict:
    """The 12.5 m/s regulator case with 0.05 deg noise: each controller on the estimate and on the true state."""
    return {name: run_in_process(regulator_case(name)) for name in ("lqg", "lqr", "mpc", "mpc_true")}


@pytest.mark.parametrize("estimated, true", [("lqg", "lqr"), ("mpc", "mpc_true")])
def test_loops_on_the_estimate_stay_within_20_percent_of_full_state(regulator_runs, estimated, true) -> None:
    on_estimate, on_state = regulator_runs[estimated].to_json(), regulator_runs[true].to_json()
    assert on_estimate["status"] == on_state["status"] == "completed"
    assert on_estimate["pitch_rmse_deg"] <= 1.2 * on_state["pitch_rmse_deg"], (on_estimate["pitch_rmse_deg"],
                                                                            on_state["pitch_rmse_deg"])


def test_estimated_pitch_rate_rmse_is_reported_and_informative(regulator_runs) -> None:
    result = regulator_runs["lqg"]
    report = result.to_json()["estimation"]
    error = result.estimates[:, 3] - result.states[:-1, 3]
    assert report["pitch_rate_rmse_deg_s"] == pytest.approx(math.degrees(math.sqrt(np.mean(error ** 2))))
    again = run_in_process(regulator_case("lqg", duration=0.5))
    assert np.array_equal(again.estimates, result.estimates[:50])  # deterministic: the sensor's seed
    # The filter's steady-state covariance does not depend on the data: run it on anything until converged.
    kf = result.scenario.build_estimator()
    for _ in range(300):
        kf.update((0.0, 0.0))
        kf.observe_applied(0.0)
    stated = math.degrees(math.sqrt(kf.covariance[3, 3]))
    # Not overconfident on the nonlinear plant (its process noise covers the spring the model leaves out),
    # and far below the noise of a rate differenced from the pitch readings (0.05 deg sqrt 2 / dt = 7 deg/s).
    assert report["pitch_rate_rmse_deg_s"] <= stated, (report, stated)
    assert report["pitch_rate_rmse_deg_s"] < 0.15 * 0.05 * math.sqrt(2) / DT
    assert report["pitch_rmse_deg"] < 0.05  # the filter averages the encoder's noise down
    assert report["held_steps"] == 0 and report["steps"] == result.scenario.steps
    plain = load_scenario(os.path.join(SCENARIOS, "u12p5_regulator_best.yaml"), ["duration=0.1"])
    assert "estimation" not in run_in_process(plain).to_json()  # no sensor: the run's JSON as before


@pytest.mark.slow
def test_lockstep_ros_run_equals_the_in_process_one_and_records_both_topics(tmp_path) -> None:
    """``run --ros`` with a sensor: the simulator publishes the measurement, state_estimator the estimate, the
    LQG reads it and the LQR the true state (hot standby, switch at 0.5 s); to 1e-9 the in-process run."""
    import json
    import subprocess
    import sys

    from aeroelastic_control.analysis.bag_analysis import compare_metrics
    from aeroelastic_control.bag.reader import read_bag
    from aeroelastic_control.core import contract
    from aeroelastic_control.core.timebase import StepClock
    from stack_helpers import ros_run_json

    doc = load_document(os.path.join(SCENARIOS, "demo_switch.yaml"))
    lqi = doc["controllers"]["lqr"]
    doc.update(name="sensor_stack", duration=1.0, sensor=dict(NOISY, delay_steps=1), active="lqr",
               controllers={"lqg": dict(lqi), "lqr": {**lqi, "state_source": True}}, fallback="lqr",
               switches=[{"t": 0.5, "controller": "lqg"}])
    path = tmp_path / "sensor.yaml"
    path.write_text(json.dumps(doc))
    bag = tmp_path / "bag"
    out = ros_run_json(path, bag, timeout=120)
    assert out["exit_codes"][contract.ESTIMATOR_NODE] == 0 and out["status"] == "completed"
    reference = run_in_process(load_scenario(str(path)))
    untimed = lambda metrics: {k: v for k, v in metrics.items() if k != "solve_time_ms"}  # noqa: E731 - wall clock
    assert compare_metrics(untimed(out), untimed(reference.to_json()), tol=1e-9) == []
    assert [s["controller"] for s in out["segments"]] == ["lqr", "lqg"]
    # The estimation figures of the run come back from the bag too (run --ros analyses the bag it recorded).
    assert out["estimation"] == pytest.approx(reference.to_json()["estimation"], rel=1e-9, abs=1e-12)
    data = read_bag(bag, topics=[contract.MEASUREMENT_TOPIC, contract.STATE_ESTIMATE_TOPIC, contract.STATE_TOPIC,
                                 contract.DIAGNOSTICS_TOPIC])
    assert data.problems == []
    clock, by_topic = StepClock.from_seconds(0.01), {}
    for m in data.messages:
        by_topic.setdefault(m.topic, []).append(m.message)
    n = reference.steps
    for topic in (contract.MEASUREMENT_TOPIC, contract.STATE_ESTIMATE_TOPIC):  # every state measured, estimated
        assert [clock.step_of(m.header.stamp) for m in by_topic[topic]] == list(range(n + 1)), topic
    measured = np.array([list(m.position) for m in by_topic[contract.MEASUREMENT_TOPIC]])[:n]
    estimated = np.array([[*m.position, *m.velocity] for m in by_topic[contract.STATE_ESTIMATE_TOPIC]])[:n]
    states = np.array([[*m.position, *m.velocity] for m in by_topic[contract.STATE_TOPIC]])
    assert np.allclose(measured, reference.measurements, rtol=0, atol=1e-9)
    assert np.allclose(estimated, reference.estimates, rtol=0, atol=1e-9)
    assert np.allclose(states, reference.states, rtol=0, atol=1e-9)
    # The covariance in the estimator's diagnostics: the final step's status, the filter's P of that step.
    final = [contract.diagnostic_values(st) for m in by_topic[contract.DIAGNOSTICS_TOPIC] for st in m.status
             if st.name == contract.ESTIMATOR_NODE][-1]
    assert int(final[contract.KEY_STAMP]) == n * clock.dt_ns and int(final[contract.KEY_STEPS]) == n + 1
    covariance = np.array([float(v) for v in final[contract.KEY_COVARIANCE].split()]).reshape(4, 4)
    assert np.allclose(covariance, covariance.T) and np.all(np.linalg.eigvalsh(covariance) > 0)
    # The node refuses a scenario without a sensor: one line naming the parameter, exit code 2.
    refused = subprocess.run([sys.executable, "-m", "aeroelastic_control.ros.estimator_node", "--ros-args", "-p",
                              f"scenario:={os.path.join(SCENARIOS, 'demo_switch.yaml')}"], capture_output=True,
                             text=True, timeout=60)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "parameter 'scenario'" in refused.stderr and "has no sensor section" in refused.stderr


def test_the_studys_cases_fly_alone_as_in_hot_standby() -> None:
    """The report flies each controller of a wins case alone: the same run, to the bit, as with the case's other
    controllers (two MPCs among them) in hot standby on the same estimator (2 s of the 12.5 m/s case)."""
    from aeroelastic_control.report.where_mpc_wins import flown_alone

    path = os.path.join("config", "scenarios", "wins_sensor_u12p5.yaml")
    alone = dict(flown_alone(path, "lqg").raw, duration=2.0)
    together = run_in_process(load_scenario(os.path.join(package_root(), path), ["active=lqg", "duration=2.0"]))
    single = run_in_process(Scenario.from_dict(alone, base_dir=SCENARIOS))
    assert list(together.scenario.controllers) == ["mpc", "mpc_true", "lqg", "lqr"]
    assert np.array_equal(single.states, together.states) and np.array_equal(single.estimates, together.estimates)


def test_a_ros_run_with_a_sensor_starts_the_estimator_and_counts_its_readers(tmp_path) -> None:
    """The run plan: the estimator before the controllers, waiting for the recorder and the controllers on the
    estimate; the simulator waiting for the state's readers (those on the true state), the measurement's
    (estimator and recorder) and the applied flap's (every controller, the recorder, the estimator; the runner reads
    it only in a lockstep run with timed events, which this case has none of: node table, WITH_LOCKSTEP_EVENTS)."""
    from aeroelastic_control.rosrun.plan import controller_process, plan_nodes

    def params(proc) -> dict[str, str]:
        args = proc.argv[proc.argv.index("--ros-args") + 1:]
        return dict(a.split(":=", 1) for a in args[1::2] if ":=" in a)

    sensed = plan_nodes(regulator_case("lqg"), "x.yaml", [], str(tmp_path / "bag"), str(tmp_path), "r1")
    names = [p.name for p in sensed]
    assert names[:3] == ["recorder_node", "state_estimator", controller_process("lqg")] and names[-1] == "sim_node"
    estimator, sim = params(sensed[1]), params(sensed[-1])
    assert estimator["min_estimate_subscribers"] == "2" and controller_process("lqg") in estimator["peer_nodes"]
    assert (sim["min_state_subscribers"], sim["min_measurement_subscribers"], sim["min_applied_subscribers"]) == \
        ("3", "2", "3")
    plain = plan_nodes(load_scenario(os.path.join(SCENARIOS, "demo_switch.yaml")), "x.yaml", [],
                       str(tmp_path / "bag2"), str(tmp_path), "r2")
    assert "state_estimator" not in [p.name for p in plain]
    assert "min_measurement_subscribers" not in params(plain[-1]) and params(plain[-1])["min_state_subscribers"] == "5"


def test_a_non_finite_measurement_is_held_and_counted_as_a_rejected_input() -> None:
    """The estimator node's core (the node's StandbyCore answering with the scenario's filter; no ROS): a NaN
    measurement of the run is still taken for its step (the estimate held, so every step is answered) and
    counted as a rejected input with its reason, as a controller counts a malformed state; a NaN measurement of
    another run is a stray, not a rejection."""
    from aeroelastic_control.loop.standby import EstimatorAnswerer, StandbyCore, StateGate

    scenario = load_scenario(os.path.join(SCENARIOS, "wins_sensor_u12p5.yaml"))
    estimator = scenario.build_estimator()
    dt_ns = round(scenario.plant.dt * 1e9)
    core = StandbyCore(EstimatorAnswerer(estimator), StateGate(dt_ns, run_id="r1", max_step=scenario.steps))
    frame = ("r1", 0)
    measurements = [np.array([0.001, 0.02]), np.array([math.nan, 0.019]), np.array([0.0011, math.inf])]
    verdicts, statuses = [], []
    for k, y in enumerate(measurements):
        verdicts.append(core.offer_state(frame, k * dt_ns, y, None, 0.0, 0.0))
        if k:
            core.offer_applied(frame, (k - 1) * dt_ns, 0.0)
        statuses += [a.info.status for a in core.answers()]
    assert [v.accepted for v in verdicts] == [True, True, True]
    assert [v.malformed for v in verdicts] == [False, True, True] and "non-finite" in verdicts[1].reason
    assert statuses == [OK, HELD, HELD] and estimator.held == 2
    assert (core.rejected, core.steps, core.stray_states) == (2, 3, 0)
    stray = core.offer_state(("other", 0), 3 * dt_ns, np.array([math.nan, math.nan]), None, 0.0, 0.0)
    assert not stray.accepted and not stray.malformed
    assert (core.rejected, core.stray_states) == (2, 1)


def test_the_estimator_node_publishes_each_answers_own_estimate() -> None:
    """When several measurements are answered in one go (the flap applied before the second arrives late), each
    estimate goes out with what the filter had after that measurement, not the latest one twice: the node in
    this process, its estimates read back by a subscription, against the same filter run by hand."""
    import rclpy
    from sensor_msgs.msg import JointState

    from aeroelastic_control.ros import messages as ifc
    from aeroelastic_control.core import contract
    from aeroelastic_control.ros.estimator_node import StateEstimatorNode

    path = os.path.join(SCENARIOS, "wins_sensor_u12p5.yaml")
    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        node = StateEstimatorNode(context=context, cli_args=["--ros-args", "-p", f"scenario:={path}", "-p",
                                                             "run_id:=r1", "-p", "min_estimate_subscribers:=0"])
        reader = rclpy.create_node("estimate_reader", context=context)
        got: list[tuple[int, np.ndarray]] = []
        reader.create_subscription(JointState, contract.STATE_ESTIMATE_TOPIC, lambda m: got.append(
            (contract.stamp_to_ns(m.header.stamp), np.array([*m.position, *m.velocity]))), ifc.STATE_QOS)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(reader)
        deadline = time.monotonic() + 20
        while node.estimate_pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the reader never matched"
            executor.spin_once(timeout_sec=0.05)
        dt_ns = node.core.gate.dt_ns
        frame = ("r1", 0)
        measurements = [np.array([0.001, 0.02]), np.array([0.0012, 0.018])]
        for k, y in enumerate(measurements):  # queued, not answered yet: the flap applied over step 0 is missing
            node.core.offer_state(frame, k * dt_ns, y, None, time.monotonic(), 0.0)
        node.core.offer_applied(frame, 0, 0.01)
        node._answer_ready(force=False)  # both answered in one call
        while len(got) < 2:
            assert time.monotonic() < deadline, f"estimates received: {len(got)}"
            executor.spin_once(timeout_sec=0.05)
        by_hand = load_scenario(path).build_estimator()
        first = by_hand.update(measurements[0])
        by_hand.observe_applied(0.01)
        second = by_hand.update(measurements[1])
        assert [stamp for stamp, _ in got] == [0, dt_ns]
        assert np.allclose(got[0][1], first, rtol=0, atol=1e-12) and np.allclose(got[1][1], second, rtol=0, atol=1e-12)
        assert not np.allclose(first, second)
        # A NaN measurement through the node's callback: counted in the rejected_inputs its status reports.
        node._on_measurement(ifc.measurement_to_msg([math.nan, 0.02], 2 * dt_ns, contract.sim_frame_id("r1", 0)))
        node.core.offer_applied(frame, dt_ns, 0.0)
        node._answer_ready(force=False)
        _, values, _, _ = node._pending_report  # the latest estimate's status, not published yet
        values = {key: str(value) for key, value in values.items()}
        assert (node.rejected, values[contract.KEY_REJECTED], values[contract.KEY_STATUS]) == (1, "1", HELD)
        shutdown_executor(executor)
        node.destroy_node()
        reader.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
