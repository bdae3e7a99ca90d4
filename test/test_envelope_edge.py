"""The edge of the envelope (issue 31): the edge schedule's MPC against the physical limit, the rate schedule's
under a 100 deg/s flap-rate limit, the bisection of ``aeroelastic envelope --edge``, the schedule entry's ``order``
key.

The physical limits are the issue's table (whole-run optimal control on the exact plant, regulator, nonlinear
plant, 5 deg, 10 s, |flap| <= 15 deg), recomputed by ``aeroelastic limit``; a controller cannot beat them, so
every MPC value is checked from both sides (the lower side with the limit solver's 0.005 deg margin, as
test_envelope.py does).
"""

from __future__ import annotations

import os

import pytest

from aeroelastic_control.cli.main import main
from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.studies.envelope import EnvelopePoint, EnvelopeSettings, point_document, run_point, scheduled_design
from aeroelastic_control.studies.envelope_edge import EDGE_RESOLUTION_M_S, bisect_edge, controller_holds, limit_holds
from volterra_mpc.kernels import KernelSet
from volterra_mpc.models import check_kernels
from volterra_mpc.schedule import KernelSchedule
from volterra_mpc.settings import MPCSettings

ROOT = package_root()
EDGE_SCHEDULE = os.path.join("config", "kernels", "schedule_edge")
RATE_SCHEDULE = os.path.join("config", "kernels", "schedule_rate")
#: The issue's physical limits, deg: (airspeed, rate limit deg/s or None) -> pitch RMSE.
LIMITS = {(35.0, None): 0.774, (40.0, None): 0.959, (25.0, 100.0): 0.736, (27.0, 100.0): 0.7955,
          (28.0, 100.0): 0.839, (29.0, 100.0): 0.924}


def _mpc(airspeed: float, rate: float | None, kernels: str):
    settings = EnvelopeSettings(controllers=("volterra_mpc",), airspeeds=(airspeed,), open_loop=False,
                                flap_rate_limit_deg_s=rate, kernels=kernels)
    return run_point(EnvelopePoint("volterra_mpc", airspeed, point_document(settings, "volterra_mpc", airspeed)))


def _edge_mpc(airspeed: float, rate: float | None):
    return _mpc(airspeed, rate, EDGE_SCHEDULE)


# --------------------------------------------------------------------------- the MPC at the edge
@pytest.mark.parametrize("airspeed", [35.0, 40.0])
def test_edge_schedule_mpc_within_1_05_of_the_physical_limit(airspeed: float) -> None:
    """Without a rate limit: <= 1.05 x the limit (the shipped order-1 schedule gives 1.148 at 40 m/s, 1.20 x)."""
    limit = LIMITS[(airspeed, None)]
    p = _edge_mpc(airspeed, None)
    assert p.status == "completed" and p.suppressed and p.not_ok_steps == 0, p
    assert limit - 0.005 <= p.pitch_rmse_deg <= 1.05 * limit, p.pitch_rmse_deg


@pytest.mark.heavy
@pytest.mark.parametrize("airspeed", [25.0, 27.0, 28.0, 29.0])
def test_the_edge_design_on_the_exact_order_2_expansion_reaches_the_rate_limited_limit(airspeed: float) -> None:
    """The design (order 2, 0.3 s, nodes 0.01 s) under 100 deg/s on ``kernels: exact``: within 1.10 x the limit
    (1.000-1.056 measured). Not an acceptance (exact kernels are the plant's): it shows that what the identified
    sets miss under a rate limit is the model (their V0 is linear in the state), not the MPC's formulation."""
    limit = LIMITS[(airspeed, 100.0)]
    settings = EnvelopeSettings(controllers=("volterra_mpc",), airspeeds=(airspeed,), open_loop=False,
                                flap_rate_limit_deg_s=100.0, kernels="exact")
    doc = point_document(settings, "volterra_mpc", airspeed)
    doc["controllers"]["volterra_mpc"].update(scheduled_design(EDGE_SCHEDULE, airspeed))
    p = run_point(EnvelopePoint("volterra_mpc", airspeed, doc))
    assert p.status == "completed" and p.suppressed, p
    assert limit - 0.005 <= p.pitch_rmse_deg <= 1.10 * limit, p.pitch_rmse_deg


@pytest.mark.xfail(strict=True, reason="issue 31 not met under a rate limit: the identified order-2 sets' V0 is "
                                       "linear in the state (docs/envelope.md, 'The edge'); the run diverges")
def test_edge_schedule_mpc_under_a_rate_limit_within_1_10_of_the_physical_limit() -> None:
    """27 m/s under 100 deg/s on the edge schedule: the acceptance's <= 1.10 x 0.7955 (strict: passing is news)."""
    p = _edge_mpc(27.0, 100.0)
    assert p.suppressed and p.pitch_rmse_deg <= 1.10 * LIMITS[(27.0, 100.0)], p


@pytest.mark.parametrize("airspeed", [25.0, 27.0, 28.0, 29.0])
def test_rate_schedule_mpc_under_100_deg_s_within_1_10_of_the_physical_limit(airspeed: float) -> None:
    """The rate schedule (order 2, identified with a 3 deg excitation; 0.48 s, nodes every 0.08 s) under 100 deg/s:
    <= 1.10 x the limit and not below it (1.001-1.005 measured; the shipped schedule 1.05 / 1.14 / 1.26 at 25-28
    m/s and diverging at 29)."""
    limit = LIMITS[(airspeed, 100.0)]
    p = _mpc(airspeed, 100.0, RATE_SCHEDULE)
    assert p.status == "completed" and p.suppressed and p.not_ok_steps == 0, p
    assert limit - 0.005 <= p.pitch_rmse_deg <= 1.10 * limit, p.pitch_rmse_deg


@pytest.mark.xfail(strict=True, reason="issue 31 not met: 30 m/s under 100 deg/s diverges on every schedule and "
                                       "design tried (docs/envelope.md)")
def test_rate_schedule_mpc_holds_the_wing_at_30_m_s_under_100_deg_s() -> None:
    p = _mpc(30.0, 100.0, RATE_SCHEDULE)
    assert p.status == "completed" and p.suppressed, p


def _identified_order_2(directory: str) -> KernelSchedule:
    """The schedule of ``directory`` after checking every entry: an order-2 set identified in closed loop at the
    entry's airspeed (not the exact expansion), memory >= the horizon, held-out NMSE below 5 %."""
    schedule = KernelSchedule.load(os.path.join(ROOT, directory))
    for entry in schedule.entries:
        kernels = KernelSet.load(entry.file)
        assert kernels.order == 2 and entry.order == 2 and kernels.airspeed == pytest.approx(entry.airspeed)
        assert kernels.validation["closed_loop"] is True
        assert min(kernels.memory_s.values()) >= entry.horizon - 1e-9
        assert max(v["nmse"] for v in kernels.validation["held_out"].values()) < 0.05, entry
    return schedule


@pytest.mark.parametrize("directory, span, at, design", [
    (RATE_SCHEDULE, (24.0, 30.0), 27.0, (2, 0.48, 0.08)),  # every 1 m/s from 24 to 30
    (EDGE_SCHEDULE, (25.0, 45.0), 40.0, (2, 0.3, 0.01)),   # at least 25-45 m/s
])
def test_the_edge_and_rate_schedules_are_identified_order_2_with_their_designs(directory, span, at, design) -> None:
    """Each entry identified (:func:`_identified_order_2`), the airspeeds covered, and the design the envelope then
    runs at ``at``."""
    airspeeds = list(_identified_order_2(directory).airspeeds())
    assert airspeeds[0] <= span[0] and airspeeds[-1] >= span[1]
    if directory == RATE_SCHEDULE:
        assert airspeeds == [float(u) for u in range(24, 31)]
    chosen = scheduled_design(directory, at)
    assert (chosen["order"], chosen["horizon"], chosen["node_spacing"]) == design


# --------------------------------------------------------------------------- the schedule entry's order
def _schedule(tmp_path, order_text: str):
    src = KernelSchedule.load(os.path.join(ROOT, EDGE_SCHEDULE)).nearest(40.0).file
    (tmp_path / "k.npz").write_bytes(open(src, "rb").read())
    (tmp_path / "index.yaml").write_text("format: aeroelastic_control.kernel_schedule\nformat_version: 1\n"
                                         f"entries:\n  - {{airspeed: 40, file: k.npz{order_text}}}\n")
    return str(tmp_path)


def test_a_schedule_entrys_order_replaces_the_controllers(tmp_path) -> None:
    directory = _schedule(tmp_path, ", order: 2, horizon: 0.3, node_spacing: 0.01")
    settings = MPCSettings(kernels=directory, order=1, control_horizon=0.01, first_node="free")
    entry = KernelSchedule.load(directory).entries[0]
    assert settings.for_entry(entry).order == 2 and settings.order == 1


@pytest.mark.parametrize("order", ["4", "0", "1.5", "true", "'2'"])
def test_a_bad_schedule_entry_order_is_one_line_naming_the_key(tmp_path, order: str) -> None:
    directory = _schedule(tmp_path, f", order: {order}")
    with pytest.raises(ConfigError, match=r"entries\[0\]\.order: expected 1, 2 or 3"):
        KernelSchedule.load(directory)


def test_an_entry_order_above_its_files_is_refused_naming_the_entry(tmp_path) -> None:
    directory = _schedule(tmp_path, ", order: 3")
    with pytest.raises(ConfigError, match=r"^volterra_mpc\.kernels: .*index\.yaml: the entry at 40 m/s \(order 3\): "
                                          r".*has order 2"):
        check_kernels(MPCSettings(kernels=directory, control_horizon=0.01, first_node="free"))


# --------------------------------------------------------------------------- the bisection
@pytest.mark.parametrize("edge", [10.0, 23.37, 33.2, 59.9])
def test_bisection_finds_a_known_edge_to_its_resolution(edge: float) -> None:
    found, tried = bisect_edge(lambda u: u <= edge, 10.0, 60.0)
    assert found is not None and found <= edge < found + EDGE_RESOLUTION_M_S
    assert (found - 10.0) / EDGE_RESOLUTION_M_S == pytest.approx(round((found - 10.0) / EDGE_RESOLUTION_M_S))
    assert all(held == (u <= edge) for u, held in tried)
    assert len(tried) <= 2 + 7  # the ends, then log2(50 / 0.5) halvings


def test_bisection_ends_none_below_and_high_above_the_range() -> None:
    assert bisect_edge(lambda u: False, 10.0, 60.0) == (None, [(10.0, False)])
    assert bisect_edge(lambda u: True, 10.0, 60.0) == (60.0, [(10.0, True), (60.0, True)])
    with pytest.raises(ConfigError, match="^--edge-range"):
        bisect_edge(lambda u: True, 60.0, 10.0)


def test_controller_holds_is_the_envelope_criterion() -> None:
    """The LQR holds the wing at 12 m/s (below the flutter speed, 12.37) and loses it at 40 m/s (the envelope's
    table: its edge is below 30 m/s)."""
    settings = EnvelopeSettings(controllers=("lqr",), airspeeds=(12.0,), open_loop=False, kernels="exact")
    assert controller_holds(settings, "lqr", 12.0) and not controller_holds(settings, "lqr", 40.0)


def test_physical_limit_holds_at_a_feasible_airspeed() -> None:
    settings = EnvelopeSettings(controllers=("lqr",), airspeeds=(20.0,), open_loop=False, kernels="exact")
    assert limit_holds(settings, 20.0)


# --------------------------------------------------------------------------- the command line
@pytest.mark.parametrize("args, flag", [(["--edge-range", "60:10"], "--edge-range"),
                                        (["--edge-range", "abc"], "--edge-range"),
                                        (["--edge-range", "10:20:30"], "--edge-range"),
                                        (["--edge-range", "10:200"], "--edge-range"),
                                        (["--flap-rate-limit-deg-s", "-1"], "--flap-rate-limit-deg-s")])
def test_cli_edge_bad_input_is_one_line_naming_the_flag(tmp_path, capsys, args, flag) -> None:
    out = tmp_path / "out"
    assert main(["envelope", "--edge", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"aeroelastic envelope: error: {flag}: ")
    assert not out.exists()


def test_cli_edge_writes_the_table_and_json(tmp_path, capsys) -> None:
    """The LQR from 10 to 12 m/s: held at both ends without a rate limit (the edge is the range's top, shown as
    '>= 12'); under 100 deg/s not even at 10 m/s (its gain rate-limited, the 5 deg start leaves a limit cycle)."""
    import json

    out = tmp_path / "edge"
    assert main(["envelope", "--edge", "--controllers", "lqr", "--edge-range", "10:12", "--no-physical-limit",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "envelope_edge.json").read_text())
    assert [(e["controller"], e["flap_rate_limit_deg_s"], e["edge_m_s"]) for e in doc["edges"]] == \
        [("lqr", None, 12.0), ("lqr", 100.0, None)]
    table = (out / "envelope_edge.md").read_text()
    assert "| LQR (demo LQI) | >= 12 | below the range |" in table and ">= 12" in capsys.readouterr().out
