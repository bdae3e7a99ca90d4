"""Honest failure of in-process runs and of the scenario check: divergence, run health, solver status,
size bounds, hostile or unreadable scenario files.

Every command-line case runs the real ``aeroelastic`` entry point and parses its JSON with a strict parser (no
NaN, no Infinity): in this process (:mod:`cli_in_process`), but for the exit code 3 of a diverged run and Ctrl-C,
which run it as a process.
"""

import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from aeroelastic_control.core import run_status
from cli_in_process import run_cli
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, "config", "scenarios")
DEMO = os.path.join(SCENARIOS, "demo_switch.yaml")
AEROELASTIC = [sys.executable, "-m", "aeroelastic_control.cli"]
#: The LQR alone on the demo with a 100 deg/s flap rate limit: pitch reaches -116 deg at 2 s, then NaN.
LQR_RATE_LIMITED = ["--set", "plant.flap_rate_limit_deg_s=100", "--set", "active=lqr", "--set", "switches=[]",
                    "--set", "reference.0.pitch_deg=0"]


def cli(*args, cwd=ROOT):
    """``aeroelastic ARGS`` in this process (:func:`cli_in_process.run_cli`)."""
    return run_cli(*args, cwd=cwd)


def cli_process(*args, cwd=ROOT, timeout=180):
    """``aeroelastic ARGS`` as a process of its own."""
    return subprocess.run(AEROELASTIC + [str(a) for a in args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def _refuse_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def strict_json(text):
    """``json.loads`` that refuses NaN and Infinity."""
    return json.loads(text, parse_constant=_refuse_constant)


def assert_one_line_error(proc, *needles, code=2):
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------- divergence (status diverged, exit 3)
def test_diverging_lqr_run_stops_with_status_diverged_and_exit_3(tmp_path):
    traj = tmp_path / "t.csv"
    proc = cli_process("run", DEMO, *LQR_RATE_LIMITED, "--json", "--trajectory", traj)
    assert proc.returncode == run_status.exit_code("diverged") == 3, proc.stderr
    out = strict_json(proc.stdout)
    assert out["status"] == "diverged"
    assert 1.5 < out["diverged_at_s"] < 2.1
    steps = out["steps"]
    assert steps == round(out["diverged_at_s"] / 0.01) - 1  # the samples before the one beyond the stop
    assert math.isfinite(out["pitch_rmse_deg"]) and math.isfinite(out["control_effort_deg"])
    assert out["segments"][-1]["t_end"] == pytest.approx(steps * 0.01)
    assert "diverged at t = " in proc.stderr and "Traceback" not in proc.stderr
    with open(traj, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == steps + 1
    pitch = np.array([float(r["pitch_deg"]) for r in rows])
    assert np.all(np.isfinite(pitch)) and np.max(np.abs(pitch)) <= 45.0
    assert all(math.isfinite(float(v)) for r in rows for k, v in r.items() if v and k != "controller")


def test_diverging_run_summary_prints_the_status():
    proc = cli("run", DEMO, *LQR_RATE_LIMITED)
    assert proc.returncode == 3
    assert "status          diverged at t = " in proc.stdout
    assert "nan" not in proc.stdout.lower()


def test_pitch_stop_is_a_scenario_key():
    # Same run, a lower stop: it stops earlier.
    low = run_in_process(load_scenario(DEMO, LQR_RATE_LIMITED[1::2] + ["plant.pitch_stop_deg=10"]))
    high = run_in_process(load_scenario(DEMO, LQR_RATE_LIMITED[1::2]))
    assert low.status == high.status == "diverged"
    assert low.diverged_at_s < high.diverged_at_s
    assert np.max(np.abs(np.degrees(low.states[:, 1]))) <= 10.0


def test_step_too_large_for_the_integrator_diverges_instead_of_nan():
    proc = cli("run", os.path.join(SCENARIOS, "u12p5_open_loop.yaml"), "--set", "plant.dt=1", "--json")
    assert proc.returncode == 3, proc.stderr
    out = strict_json(proc.stdout)
    assert out["status"] == "diverged" and out["diverged_at_s"] == 1.0 and out["steps"] == 0
    assert out["control_effort_deg"] is None  # no step before the stop: null, never NaN


def test_initial_pitch_beyond_the_stop_is_refused_before_the_run():
    proc = cli("run", DEMO, "--set", "initial_state.pitch_deg=1e6")
    assert_one_line_error(proc, "initial_state.pitch_deg", "plant.pitch_stop_deg")


# --------------------------------------------------------------------------- run health in every output
def test_completed_run_json_and_summary_carry_every_health_key():
    proc = cli("run", os.path.join(SCENARIOS, "u6_open_loop.yaml"), "--json")
    assert proc.returncode == 0, proc.stderr
    out = strict_json(proc.stdout)
    for key in run_status.HEALTH_KEYS:
        assert key in out, key
    assert out["status"] == "completed" and out["diverged_at_s"] is None
    assert all(out[k] == 0 for k in ("sim_misses", "deadline_misses", "mux_holds", "stale_answers"))
    text = cli("run", os.path.join(SCENARIOS, "u6_open_loop.yaml"))
    assert text.returncode == 0 and "status          completed" in text.stdout
    assert "sim misses" not in text.stdout  # counters are printed only when non-zero


def test_run_result_status_and_exit_code():
    res = run_in_process(load_scenario(os.path.join(SCENARIOS, "u6_open_loop.yaml"), ["duration=0.5"]))
    assert (res.status, res.exit_code, res.diverged_at_s) == ("completed", 0, None)
    assert res.health_json() == {"status": "completed", "diverged_at_s": None, "sim_misses": 0,
                                 "deadline_misses": 0, "mux_holds": 0, "stale_answers": 0}


# --------------------------------------------------------------------------- sizes bounded before allocating
@pytest.mark.parametrize("override, needle", [
    ("duration=1000000000", "at most 10000000 steps"),
    ("plant.params.k_alpha1000000000=1", "spring terms up to k_alpha32"),
    ("controllers.volterra_mpc.horizon=100000", "at most 2000 steps"),
    ("controllers.volterra_mpc.pad_to=1.0e+9", "at most 2000 steps"),
    ("controllers.lqr.horizon=1.0e+6", "controllers.lqr.horizon"),
])
def test_absurd_sizes_are_refused_with_the_bound(override, needle):
    extra = ["--set", "controllers.lqr.design=fixed_horizon"] if override.startswith("controllers.lqr") else []
    proc = cli_process("run", DEMO, "--set", override, *extra, timeout=60)
    assert_one_line_error(proc, override.split("=")[0].split(".")[0], needle)


def test_node_count_is_bounded():
    proc = cli_process("run", DEMO, "--set", "controllers.volterra_mpc.node_spacing=0.01",
               "--set", "controllers.volterra_mpc.horizon=4", "--set", "plant.dt=0.01", timeout=60)
    assert_one_line_error(proc, "controllers.volterra_mpc.node_spacing", "at most 201")


def _inflating_npz(path, shape):
    """A small deflated .npz whose one array claims ``shape`` (zeros compress about 1000:1)."""
    import zipfile

    from numpy.lib import format as npy

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("c1.npy", "w", force_zip64=True) as fh:
            npy.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": shape})
            block = bytes(1 << 20)
            for _ in range(int(np.prod(shape)) * 8 >> 20):
                fh.write(block)


def test_npz_that_inflates_is_refused_from_its_header(tmp_path):
    bomb = tmp_path / "bomb.npz"
    _inflating_npz(bomb, (2, 50_000_000))  # 800 MB once loaded, under 1 MB on disk
    assert bomb.stat().st_size < 2_000_000
    proc = cli("run", os.path.join(SCENARIOS, "u12p5_regulator_best.yaml"), "--set", f"controllers.mpc.kernels={bomb}")
    assert_one_line_error(proc, "controllers.mpc.kernels", "more than 64 MB once loaded", "(2, 50000000)")


def _alias_bomb(levels=9, width=9):
    expr = "&a0 [" + ",".join(["1"] * width) + "]"
    for i in range(1, levels):
        expr = f"&a{i} [" + expr + "," + ",".join([f"*a{i - 1}"] * (width - 1)) + "]"
    return expr  # width ** levels values once expanded, a few hundred bytes of text


def test_yaml_alias_bomb_is_refused_in_a_file_and_in_set(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text("plant: {airspeed: 6}\nduration: " + _alias_bomb() + "\n")
    assert path.stat().st_size < 1000
    for proc in (cli_process("run", path, timeout=60),
                 cli_process("run", DEMO, "--set", "duration=" + _alias_bomb(), timeout=60)):
        line = assert_one_line_error(proc, "expands to more than 1000000 values")
        assert len(line) < 300


def test_large_value_in_an_error_message_is_cut_short(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("duration: [" + ",".join(["1"] * 200_000) + "]\n")
    line = assert_one_line_error(cli_process("run", path, timeout=60), "duration: expected a number",
                                 "list of 200000 items")
    assert len(line) < 300
    big = "[" + ",".join(["[1, 2]"] * 10_000) + "]"
    line = assert_one_line_error(cli("run", DEMO, "--set", "initial_state.plunge=" + big), "initial_state.plunge")
    assert len(line) < 300


@pytest.mark.parametrize("text, needle", [
    ("duration: &a [*a]\n", "recursive YAML alias"),
    ("duration: " + "[" * 100 + "]" * 100 + "\n", "nested"),
    ("duration: " + "[" * 100000 + "]" * 100000 + "\n", "nested"),
])
def test_recursive_or_deep_yaml_is_refused(tmp_path, text, needle):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert_one_line_error(cli_process("run", path, timeout=60), str(path), needle)


# --------------------------------------------------------------------------- unreadable scenario files
def test_binary_scenario_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    assert_one_line_error(cli("run", path), str(path), "not a text scenario file")


def test_directory_as_scenario_file(tmp_path):
    assert_one_line_error(cli("run", tmp_path), str(tmp_path), "is a directory")


def test_scenario_file_that_cannot_be_read():
    # /proc/self/mem is a regular file that fails with EIO when read from offset 0, even for root.
    assert_one_line_error(cli("run", "/proc/self/mem"), "/proc/self/mem", "cannot read the scenario file")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_scenario_file_without_read_permission(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("duration: 1\n")
    path.chmod(0)
    assert_one_line_error(cli("run", path), str(path), "cannot read the scenario file")


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", ".", "/abs", "x y", "a\\b"])
def test_scenario_name_must_be_a_plain_name(name):
    assert_one_line_error(cli("run", DEMO, "--set", f"name={name!r}"), "name:", "not a plain name")


def test_plain_scenario_names_are_accepted():
    sc = load_scenario(DEMO, ["name=my_run-2.v1"])
    assert sc.name == "my_run-2.v1"


@pytest.mark.parametrize("text, value", [("1e6", 1e6), ("-2E-3", -2e-3), ("+3e2", 300.0), ("1_0e1", 100.0),
                                         ("2.5e3", 2500.0), (".5e1", 5.0)])
def test_yaml_1_2_exponent_floats_are_numbers(tmp_path, text, value):
    sc = load_scenario(DEMO, [f"plant.pitch_stop_deg={text}"] if value > 0 else [f"reference.0.pitch_deg={text}"])
    if value > 0:
        assert sc.plant.pitch_stop_deg == value
    else:
        assert sc.reference[0][1] == pytest.approx(math.radians(value))
    path = tmp_path / "s.yaml"
    path.write_text(f"plant: {{airspeed: 6, pitch_stop_deg: 1e6}}\nduration: 1e0\n")
    sc = load_scenario(str(path))
    assert (sc.plant.pitch_stop_deg, sc.duration) == (1e6, 1.0)


def test_yaml_1_2_floats_in_modes_param():
    proc = cli("modes", "--airspeed", "6", "--param", "k_h=2.8444e3", "--json")
    assert proc.returncode == 0, proc.stderr
    assert strict_json(proc.stdout)["flutter_speed"] == pytest.approx(12.37, abs=0.005)


# --------------------------------------------------------------------------- a solver that cannot solve says so
BEST_12P5 = os.path.join(SCENARIOS, "u12p5_regulator_best.yaml")
AT_30 = ["plant.airspeed=30", "controllers.mpc.kernels=exact"]


def test_mpc_at_30_m_s_reports_every_failed_solve_and_the_check_warns():
    sc = load_scenario(BEST_12P5, AT_30)
    assert len(sc.warnings) == 1 and sc.warnings[0].startswith("controllers.mpc: the prediction over the 4 s "
                                                               "horizon is ill-conditioned")
    # Why the flap is 0: the Hessian 2 R'R spans ~1e30 and round-off makes it indefinite for OSQP.
    mpc = sc.build_controller("mpc")
    mpc.reset(np.array(sc.initial_state), 0.0)
    assert mpc.update(0.0, sc.initial_state, 0.0) == 0.0
    assert mpc.last_solve.status == "fallback_hold" and mpc.last_solve.detail["solver_status"] == "non_convex"
    res = run_in_process(sc)
    assert res.not_ok_steps() == {"mpc": res.steps} and res.steps > 0
    assert set(res.statuses["mpc"]) == {"fallback_hold"}


def test_mpc_failures_are_visible_in_the_cli_output():
    proc = cli("run", BEST_12P5, *[a for o in AT_30 for a in ("--set", o)], "--set", "duration=0.2")
    assert proc.returncode == 0, proc.stderr
    assert "not ok steps    mpc 20" in proc.stdout
    err = proc.stderr.splitlines()
    assert any("warning: controllers.mpc: the prediction over the 4 s horizon is ill-conditioned" in e for e in err)
    assert any("warning: controller mpc: 20 of 20 steps not ok (fallback_hold 20)" in e for e in err)
    js = strict_json(cli("run", BEST_12P5, *[a for o in AT_30 for a in ("--set", o)], "--set", "duration=0.2",
                         "--json").stdout)
    assert js["not_ok_steps"] == {"mpc": 20}


def test_kernels_with_absurd_gains_fail_every_solve_and_are_warned_about(tmp_path):
    import dataclasses

    from volterra_mpc.kernels import KernelSet

    kernels = KernelSet.load(os.path.join(ROOT, "config", "kernels", "u12p5_order1.npz"))
    scaled = dataclasses.replace(kernels, coefficients=tuple(c * 1e300 for c in kernels.coefficients))
    path = tmp_path / "scaled.npz"
    scaled.save(path)
    proc = cli("run", BEST_12P5, "--set", f"controllers.mpc.kernels={path}", "--set", "duration=0.2", "--json")
    assert proc.returncode == 0, proc.stderr
    assert strict_json(proc.stdout)["not_ok_steps"] == {"mpc": 20}
    assert "RuntimeWarning" not in proc.stderr
    assert "warning: controllers.mpc: the prediction is ill-conditioned" in proc.stderr


#: Shipped scenarios that warn on purpose -> the start of the one warning they give.
WARN_ON_PURPOSE = {
    # the mismatch study: the quasi-steady kernel schedule flown on the unsteady plant (docs/plant.md)
    "wagner_mismatch_regulator.yaml": "controllers.mpc: kernels identified on the quasi_steady plant are used on "
                                      "plant.aerodynamics wagner",
    "wagner_mismatch_tracking.yaml": "controllers.mpc: kernels identified on the quasi_steady plant are used on "
                                     "plant.aerodynamics wagner",
}


def test_shipped_scenarios_raise_no_warning():
    for name in sorted(os.listdir(SCENARIOS)):
        warnings = load_scenario(os.path.join(SCENARIOS, name)).warnings
        if name in WARN_ON_PURPOSE:
            assert len(warnings) == 1 and warnings[0].startswith(WARN_ON_PURPOSE[name]), (name, warnings)
        else:
            assert warnings == (), name


# --------------------------------------------------------------------------- probes that were already clean
@pytest.mark.parametrize("tag", ["!!python/object/apply:os.system ['touch {marker}']",
                                 "!!python/name:os.system", "!!python/object:builtins.dict {{}}"])
def test_python_tags_in_a_scenario_are_refused_and_never_run(tmp_path, tag):
    marker = tmp_path / "ran"
    path = tmp_path / "s.yaml"
    path.write_text("duration: " + tag.format(marker=marker) + "\n")
    assert_one_line_error(cli("run", path), str(path), "not valid YAML", "constructor for the tag")
    proc = cli("run", DEMO, "--set", "duration=" + tag.format(marker=marker))
    assert_one_line_error(proc, "--set duration", "not valid YAML")
    assert not marker.exists()


def test_pickled_npz_kernel_file_is_refused(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path = tmp_path / "k.npz"
    np.savez(path, metadata=np.array([Payload()], dtype=object), v0=np.zeros((2, 3, 4)))
    proc = cli("run", BEST_12P5, "--set", f"controllers.mpc.kernels={path}")
    assert_one_line_error(proc, "controllers.mpc.kernels", "Object arrays cannot be loaded when allow_pickle=False")
    assert not marker.exists()
    with np.load(path, allow_pickle=True) as data:  # the payload is live: loading it with pickles runs it
        data["metadata"]
    assert marker.exists()


@pytest.mark.parametrize("override, needle", [
    ("plant.airspeedd=3", "plant.airspeedd: unknown key"),
    ("controllers.lqr.q_methd=1", "controllers.lqr.q_methd: unknown key"),
    ("plant.airspeed=fast", "plant.airspeed: expected a number, got str 'fast'"),
    ("duration=[1, 2]", "duration: expected a number, got list"),
    ("plant.nonlinear=1", "plant.nonlinear: expected true or false"),
    ("controllers.volterra_mpc.order=two", "controllers.volterra_mpc.order: expected an integer"),
])
def test_unknown_keys_and_wrong_types_are_one_line_errors(override, needle):
    assert_one_line_error(cli("run", DEMO, "--set", override), needle)


def test_ctrl_c_stops_an_in_process_run_with_status_interrupted():
    import pty
    import select
    import signal
    import time

    master, slave = pty.openpty()  # stderr on a terminal: the run reports progress, so we know it is running
    proc = subprocess.Popen(AEROELASTIC + ["run", DEMO, "--set", "duration=2000"], stdout=subprocess.PIPE,
                            stderr=slave, text=True, cwd=ROOT)
    os.close(slave)
    seen, deadline = b"", time.monotonic() + 120
    try:
        while b"% (" not in seen and time.monotonic() < deadline:
            if select.select([master], [], [], 1.0)[0]:
                seen += os.read(master, 1024)
        assert b"% (" in seen, seen
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=5)  # a run stops within a step of the signal (ms)
        except subprocess.TimeoutExpired:
            # A Ctrl-C that lands in the last instants of an OSQP solve is consumed by OSQP's own
            # SIGINT listener (a known limitation); a user presses again.
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=120)
    finally:
        proc.kill()
        os.close(master)
    assert proc.returncode == run_status.exit_code("interrupted") == 130, out
    assert "status          interrupted" in out
    steps = int(out.split("steps")[1].split()[0])
    assert 0 < steps < 200_000


@pytest.mark.parametrize("content, needle", [
    (bytes(range(128, 256)), "not a text file"),
    (b't,flap_deg\n0,"' + b"x" * 200_000 + b'"\n', "not a valid CSV"),
])
def test_unreadable_open_loop_csv_is_a_one_line_error(tmp_path, content, needle):
    (tmp_path / "flap.csv").write_bytes(content)
    path = tmp_path / "s.yaml"
    path.write_text("plant: {airspeed: 6}\nduration: 1\ncontrollers: {ol: {type: open_loop, csv: flap.csv}}\n")
    assert_one_line_error(cli("run", path), "controllers.ol.csv", "flap.csv", needle)


@pytest.mark.parametrize("where, needle", [("missing/t.csv", "does not exist"), (".", "is a directory")])
def test_trajectory_to_a_bad_path_is_refused_before_the_run(tmp_path, where, needle):
    proc = cli("run", os.path.join(SCENARIOS, "u6_open_loop.yaml"), "--trajectory", tmp_path / where)
    assert_one_line_error(proc, "--trajectory", needle)
    assert proc.stdout == ""


# --------------------------------------------------------------------------- a controller that raises mid-run
class _FailsAtNewAirspeed:
    """A real open-loop controller whose ``set_airspeed`` raises what the standby MPC's terminal factor raised at
    1e7 m/s (``solve_discrete_are``'s ValueError): a controller core failing mid-run, the runner under test."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def set_airspeed(self, airspeed):
        raise ValueError("array must not contain infs or NaNs")


def validate(options, context):  # the controller type "fails_at_new_airspeed" (module: this test file)
    from aeroelastic_control.loop import open_loop

    return open_loop.validate(options, context)


def build(schedule, context):
    from aeroelastic_control.loop import open_loop

    return _FailsAtNewAirspeed(open_loop.build(schedule, context))


def test_a_controller_failing_mid_run_ends_the_run_as_failed_with_json(monkeypatch, tmp_path, capsys):
    """The standby MPC raising in set_airspeed crashed `run` with a traceback and no JSON; now the run stops at
    that step with status failed, a `failure` naming the controller, when and the error, and the JSON of the
    steps before (exit 1)."""
    from aeroelastic_control.cli.main import main
    from aeroelastic_control.core.registry import CONTROLLER_TYPES, ControllerType

    monkeypatch.setitem(CONTROLLER_TYPES, "fails_at_new_airspeed",
                        ControllerType(__name__, "none", "none"))
    path = tmp_path / "s.yaml"
    path.write_text("plant: {airspeed: [{t: 0, U: 10}, {t: 0.5, U: 20}]}\nduration: 1.0\n"
                    "controllers:\n  lqr: {type: lqr}\n  standby: {type: fails_at_new_airspeed, flap: [{t: 0, flap_deg: 0}]}\n"
                    "active: lqr\n")
    assert main(["run", str(path), "--in-process", "--json"]) == 1
    captured = capsys.readouterr()
    out = strict_json(captured.out)
    assert out["status"] == "failed" and out["steps"] == 1  # step 1 (t = 0.01 s) is the first at another airspeed
    assert out["failure"] == ("controller standby failed at t = 0.01 s: ValueError: array must not contain infs "
                              "or NaNs")
    errors = [line for line in captured.err.splitlines() if "error" in line]
    assert errors == [f"aeroelastic run: error: {out['failure']}"] and "Traceback" not in captured.err
