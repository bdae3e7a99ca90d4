"""The report's "Data-driven peers": every identified model flown by the same MPC, and DeePC, on one record.

The cases are those of "On a plant nobody designed on" (:data:`~aeroelastic_control.report.unsteady_plant.CASE_FILES`:
the regulator from 5 deg over 10 s and the 1 deg tracking step over 8 s, |flap| <= 15 deg), at 6, 12.5, 18 and
25 m/s, on the quasi-steady plant (``plant.aerodynamics: quasi_steady``) and on the unsteady one (``wagner``).
At each airspeed and plant, every model type of ``aeroelastic identify --model`` (:data:`volterra_mpc.peer_fit.
MODEL_TYPES`, iterated: a type registered there appears here) is fitted to ONE record, which is also DeePC's
data: 10 s of band-limited random flap (5 deg peak) in open loop from rest below the flutter speed, and above it
in closed loop (the plant's LQR holds it, 1 deg peak flap added to its command), as ``aeroelastic identify``
does. The fitted files are shipped in :data:`MODEL_DIR` (``python -m aeroelastic_control.report.peers_cli fit``
writes them; the report fits a file that is missing, so a newly registered type needs no other step). The
Volterra MPC flies the shipped kernel schedules (``config/kernels/schedule``, and ``schedule_wagner`` on the
unsteady plant): its identification is many records, not this one.

Every controller has the weights tuned with the same budget (:mod:`aeroelastic_control.report.peer_tuning`,
``config/tuning/peers_tuned.yaml``). Every MPC solve has the offline budget of 1 s, so the runs are deterministic
and the section is in the compared report; the solve times go to the timing part. The physical limit of each case
is computed here: on the unsteady plant by the unsteady study's own job (the same numbers as that section), on the
quasi-steady plant by ``aeroelastic limit``'s (:func:`~aeroelastic_control.studies.physical_limit.limit_of_scenario`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
import yaml

from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report import unsteady_plant
from aeroelastic_control.report.peer_tuning import tuned_values
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario, load_document
from aeroelastic_control.studies.campaign_engine import map_items
from aeroelastic_control.studies.physical_limit import limit_of_scenario
from aeroelastic_sim.flutter import eigenvalue_flutter
from aeroelastic_sim.model import PlantParameters
from aeroelastic_sim.unsteady import Aerodynamics
from lqr_baseline.controller import LQRController
from volterra_mpc.peer_file import load_model_file
from volterra_mpc.peer_fit import MODEL_TYPES, FitOptions
from volterra_mpc.peer_identify import (CLOSED_LOOP_AMPLITUDE_DEG, DEFAULT_AMPLITUDE_DEG, DEFAULT_RECORD_S,
                                        closed_loop_record, identify_peer, simulated_record, write_record)
from volterra_mpc.peer_mpc import EXCLUDED

Progress = Callable[[str], None]

#: Section id (``aeroelastic report --only peers``).
SECTION_ID = "peers"
TITLE = "Data-driven peers: one MPC on every identified model, and DeePC"
PLANTS = ("quasi_steady", "wagner")
PLANT_LABELS = {"quasi_steady": "quasi-steady", "wagner": "unsteady (wagner)"}
AIRSPEEDS = (6.0, 12.5, 18.0, 25.0)
CASES = tuple(unsteady_plant.CASE_FILES)
DT = 0.01
#: Where the comparison's fitted models and records are (relative to the repository).
MODEL_DIR = os.path.join("config", "kernels", "peers")
VOLTERRA = "volterra"
DEEPC = "deepc"
#: DeePC's settings besides the tuned ones (``deepc_u6_regulator.yaml``'s).
DEEPC_BASE = {"type": "deepc", "outputs": ["pitch", "plunge"], "t_ini": 6, "horizon": 0.5, "w_pitch": 100,
              "w_flap": 1.0, "lambda_g": 1.0, "lambda_y": 1.0e5, "projection": False, "time_limit": 1.0}
#: Fit variants of a model type (label, options); a type not listed has one, named after it, the defaults.
VARIANTS = {"koopman": (("koopman poly2", FitOptions(degree=2)), ("koopman rbf20", FitOptions(observables="rbf"))),
            "sindy": (("sindy", FitOptions(degree=2)),)}


@dataclass(frozen=True)
class Peer:
    """One fitted model: its label (the table's), its ``aeroelastic identify --model`` type and fit options."""

    label: str
    kind: str
    options: FitOptions


def peers() -> tuple[Peer, ...]:
    """Every registered model type's variants, in :data:`MODEL_TYPES` order."""
    return tuple(Peer(label, kind, options) for kind in MODEL_TYPES
                 for label, options in VARIANTS.get(kind, ((kind, FitOptions()),)))


def controllers() -> tuple[str, ...]:
    """The table's controllers: the Volterra MPC, every peer model, DeePC."""
    return (VOLTERRA,) + tuple(p.label for p in peers()) + (DEEPC,)


@dataclass(frozen=True)
class Grid:
    """What the section runs."""

    plants: tuple[str, ...] = PLANTS
    airspeeds: tuple[float, ...] = AIRSPEEDS
    cases: tuple[str, ...] = CASES
    controllers: tuple[str, ...] | None = None
    """None: :func:`controllers` (read when the study runs, so a newly registered type is in it)."""
    curves: bool = True
    """Also the two curves (record length, sensor noise) and their figure."""

    def names(self) -> tuple[str, ...]:
        return self.controllers if self.controllers is not None else controllers()


FULL_GRID = Grid()
"""The comparison: 2 plants x 4 airspeeds x 2 cases x every controller, 16 limits, the curves."""
REDUCED_GRID = Grid(("quasi_steady",), (6.0,), ("regulator",),
                    (VOLTERRA, "subspace", "koopman poly2", "koopman rbf20", DEEPC), curves=False)
"""What ``test/test_report.py`` regenerates (5 runs and 1 limit; SINDy's 20 ms solves left out)."""


# ---------------------------------------------------------------------------- files and documents
def slug(label: str) -> str:
    return label.replace(" ", "_")


def model_file(plant: str, airspeed: float, label: str) -> str:
    """A peer's model file (relative to the repository)."""
    return os.path.join(MODEL_DIR, f"{plant}_u{airspeed:g}_{slug(label)}.npz")


def record_file(plant: str, airspeed: float) -> str:
    """The record every peer at ``plant`` and ``airspeed`` is fitted to: DeePC's data file."""
    return os.path.join(MODEL_DIR, f"{plant}_u{airspeed:g}_record.npz")


def _abs(path: str) -> str:
    return os.path.join(str(package_root()), path)


def plant_of(plant: str, airspeed: float) -> Any:
    return Aerodynamics(plant).plant(airspeed, PlantParameters())


def comparison_record(plant: str, airspeed: float) -> tuple[Any, Any, float]:
    """``(record, controller holding the plant or None, flap amplitude deg)`` (module docstring)."""
    model = plant_of(plant, airspeed)
    if airspeed < eigenvalue_flutter(PlantParameters(), plant).flutter_speed_m_s:
        return (simulated_record(model, DT, seconds=DEFAULT_RECORD_S, amplitude_deg=DEFAULT_AMPLITUDE_DEG, seed=0),
                None, DEFAULT_AMPLITUDE_DEG)
    controller = LQRController(model)
    return (closed_loop_record(model, controller, DT, seconds=DEFAULT_RECORD_S,
                               amplitude_deg=CLOSED_LOOP_AMPLITUDE_DEG, seed=0), controller,
            CLOSED_LOOP_AMPLITUDE_DEG)


def fit_condition(item: tuple[str, float, bool]) -> list[str]:
    """A pool job: the record of one plant and airspeed and every peer fitted to it, written to
    :data:`MODEL_DIR` (only the missing files unless ``force``); the files written."""
    plant, airspeed, force = item
    wanted = [p for p in peers() if force or not os.path.isfile(_abs(model_file(plant, airspeed, p.label)))]
    need_record = force or not os.path.isfile(_abs(record_file(plant, airspeed)))
    if not wanted and not need_record:
        return []
    record, controller, amplitude = comparison_record(plant, airspeed)
    model = plant_of(plant, airspeed)
    os.makedirs(_abs(MODEL_DIR), exist_ok=True)
    written = []
    for peer in wanted:
        try:
            file, _ = identify_peer(peer.kind, record, model, DT, peer.options, amplitude, controller)
        except (ConfigError, DataError, ImportError) as exc:  # its rows then say the file is missing, and why not
            written.append(f"{model_file(plant, airspeed, peer.label)} NOT fitted: {exc}")
            continue
        file.metadata["aerodynamics"] = plant  # identify_peer reads an attribute the unsteady plant does not have
        file.save(_abs(model_file(plant, airspeed, peer.label)), overwrite=True)
        written.append(model_file(plant, airspeed, peer.label))
    if need_record:
        write_record(record, DT, _abs(record_file(plant, airspeed)))
        written.append(record_file(plant, airspeed))
    return written


def held_out_nmse(plant: str, airspeed: float, label: str) -> float | None:
    """The held-out chirp NMSE of a peer's model file (its metadata), None for DeePC and the Volterra MPC."""
    if label in (VOLTERRA, DEEPC):
        return None
    file = load_model_file(_abs(model_file(plant, airspeed, label)), label)
    return float(file.metadata["held_out_nmse"]["chirp"])


def case_document(case: str, plant: str, airspeed: float) -> dict[str, Any]:
    """The case's scenario document at ``airspeed`` on ``plant``, its controllers as the file has them."""
    doc = load_document(_abs(unsteady_plant.CASE_FILES[case]))
    doc["plant"] = {**doc["plant"], "airspeed": airspeed, "aerodynamics": plant}
    return doc


def controller_options(case: str, plant: str, airspeed: float, name: str, *, tuned: bool = True) -> dict[str, Any]:
    """The options of controller ``name`` in ``case`` on ``plant`` at ``airspeed``, the tuned values applied
    (``tuned``; else the untuned start of the tuning)."""
    mpc = dict(case_document(case, plant, airspeed)["controllers"]["mpc_wagner" if plant == "wagner" else "mpc"])
    if name == VOLTERRA:
        options = mpc
    elif name == DEEPC:
        options = {**DEEPC_BASE, "data": _abs(record_file(plant, airspeed))}
    else:
        options = {"type": "peer_mpc", "model": _abs(model_file(plant, airspeed, name)),
                   **{k: v for k, v in mpc.items() if k not in EXCLUDED and k != "type"}}
    return {**options, **(tuned_values(case, name) if tuned else {})}


def scenario(case: str, plant: str, airspeed: float, name: str) -> Scenario:
    """The case flown by controller ``name`` alone (as :func:`slug` of it; None: the open loop)."""
    doc = case_document(case, plant, airspeed)
    flown = None if name is None else slug(name)  # a controller's name is a ROS name
    controllers_ = {} if name is None else {flown: controller_options(case, plant, airspeed, name)}
    doc.update(controllers=controllers_, active=flown, switches=[])
    return Scenario.from_dict(doc, base_dir=os.path.dirname(_abs(unsteady_plant.CASE_FILES[case])), warnings=False)


# ---------------------------------------------------------------------------- the runs
@dataclass(frozen=True)
class PeerRow:
    """One controller on one case, plant and airspeed (``controller`` set), or that case's limit (None)."""

    plant: str
    airspeed: float
    case: str
    controller: str | None = None
    pitch_rmse_deg: float | None = None
    control_effort_deg: float | None = None
    not_ok: int | None = None
    """Steps whose solve was not ``ok`` (a fallback applied)."""
    status: str = ""
    """``completed``, ``diverged at T s``, or why it did not run (a limit: ``not converged ...``)."""
    nmse: float | None = None
    median_ms: float | None = None
    p99_ms: float | None = None

    def key(self) -> tuple[str, float, str, str | None]:
        return (self.plant, self.airspeed, self.case, self.controller)


def run_job(item: tuple[str, float, str, str]) -> PeerRow:
    """A pool job: one controller on one case, in process."""
    plant, airspeed, case, name = item
    try:
        nmse = held_out_nmse(plant, airspeed, name)
        result = run_in_process(scenario(case, plant, airspeed, name))
    except (ConfigError, DataError, ValueError, OSError, RuntimeError) as exc:
        return PeerRow(plant, airspeed, case, name, status=f"not run: {str(exc).splitlines()[0][:160]}")
    status = "completed" if result.status == "completed" else (
        f"diverged at {result.diverged_at_s:.2f} s" if result.diverged_at_s is not None else result.status)
    times = np.asarray(result.solve_times[slug(name)], float) * 1e3
    times = times[np.isfinite(times)]
    return PeerRow(plant, airspeed, case, name, result.pitch_rmse_deg, result.control_effort_deg,
                   sum(s != "ok" for s in result.statuses[slug(name)]), status, nmse,
                   float(np.median(times)) if times.size else None,
                   float(np.percentile(times, 99)) if times.size else None)


def limit_job(item: tuple[str, float, str]) -> PeerRow:
    """A pool job: the physical limit of one case (module docstring)."""
    plant, airspeed, case = item
    if plant == "wagner":  # the unsteady study's own job: the same numbers as "On a plant nobody designed on"
        row = unsteady_plant.limit_job((case, "ideal", airspeed))
        return PeerRow(plant, airspeed, case, None, row.pitch_rmse_deg, status=row.status)
    try:
        result = limit_of_scenario(scenario(case, plant, airspeed, VOLTERRA))
    except (ConfigError, RuntimeError) as exc:
        return PeerRow(plant, airspeed, case, None, status=f"not computed: {exc}")
    status = "completed" if result.converged else f"not converged in {result.iterations} iterations"
    return PeerRow(plant, airspeed, case, None, result.pitch_rmse_deg, status=status)


@dataclass
class PeersResult:
    grid: Grid
    rows: list[PeerRow] = field(default_factory=list)
    curves: dict[str, dict[float, dict[str, str]]] = field(default_factory=dict)
    """``{"length": {s: {controller: ratio or why}}, "noise": {deg: ...}}`` (when the grid has the curves)."""
    curve_limit_deg: float | None = None
    interrupted: bool = False

    def row(self, plant: str, airspeed: float, case: str, controller: str | None) -> PeerRow | None:
        return next((r for r in self.rows if r.plant == plant and r.case == case and r.controller == controller
                     and abs(r.airspeed - airspeed) < 1e-9), None)


def _job(item: tuple[str, tuple[Any, ...]]) -> Any:
    kind, arg = item
    if kind == "limit":
        return limit_job(arg)  # type: ignore[arg-type]
    if kind == "curve":
        from aeroelastic_control.report.peer_curves import curve_point  # peer_curves imports this module
        return curve_point(arg)  # type: ignore[arg-type]
    return run_job(arg)  # type: ignore[arg-type]


def study_items(grid: Grid, known: Sequence[tuple[str, float, str]] = ()) -> list[tuple[str, tuple[Any, ...]]]:
    """The limits (but the ``known`` ones), then the curves' points, then every run."""
    from aeroelastic_control.report.peer_curves import curve_items  # peer_curves imports this module

    items: list[tuple[str, tuple[Any, ...]]] = [("limit", (p, u, c)) for p in grid.plants for u in grid.airspeeds
                                                for c in grid.cases if (p, u, c) not in known]
    items += [("curve", arg) for arg in curve_items()] if grid.curves else []
    return items + [("run", (p, u, c, k)) for p in grid.plants for u in grid.airspeeds for c in grid.cases
                    for k in grid.names()]


def known_limits(unsteady: Any) -> list[PeerRow]:
    """The unsteady study's limits of the ideal variant (``unsteady``: its result, or None), as this section's."""
    rows = [] if unsteady is None else [r for r in unsteady.rows if r.controller is None and r.variant == "ideal"]
    return [PeerRow("wagner", r.airspeed, r.case, None, r.pitch_rmse_deg, status=r.status) for r in rows]


def run_study(jobs: int = 1, progress: Progress | None = None, grid: Grid = FULL_GRID,
              known: Sequence[PeerRow] = ()) -> PeersResult:
    """Fit what is missing, then every limit (but the ``known`` ones: :func:`known_limits`), curve point and run of
    ``grid`` in ``jobs`` processes."""
    fits = map_items(fit_condition, [(p, u, False) for p in grid.plants for u in grid.airspeeds], jobs)
    for written in fits.results:
        if written and progress:
            progress(f"peers: fitted {', '.join(written)}")
    count = 0

    def done(row: Any) -> None:
        nonlocal count
        count += 1
        if progress and isinstance(row, PeerRow):
            progress(f"peers: {row.plant} {row.airspeed:g} m/s {row.case} {row.controller or 'limit'} done ({count})")

    known = [r for r in known if r.plant in grid.plants and r.case in grid.cases
             and any(abs(r.airspeed - u) < 1e-9 for u in grid.airspeeds)]
    pool = map_items(_job, study_items(grid, [r.key()[:3] for r in known]), jobs, done)
    out = PeersResult(grid, list(known), interrupted=pool.interrupted or fits.interrupted)
    for value in pool.results:
        if isinstance(value, PeerRow):
            out.rows.append(value)
        else:
            kind, x, point, limit = value
            out.curves.setdefault(kind, {})[x] = point
            out.curve_limit_deg = limit
    return out


# ---------------------------------------------------------------------------- the campaign file
CAMPAIGN_FILE = os.path.join("config", "campaigns", "peers.yaml")
#: Each case's keys in the campaign (the case files differ in these only).
CASE_KEYS = {"regulator": {"initial_state.pitch_deg": 5.0, "reference.0.pitch_deg": 0.0, "duration": 10.0},
             "tracking": {"initial_state.pitch_deg": 0.0, "reference.0.pitch_deg": 1.0, "duration": 8.0}}


def _relative(options: dict[str, Any]) -> dict[str, Any]:
    root = str(package_root()) + os.sep
    return {k: (v[len(root):] if isinstance(v, str) and v.startswith(root) else v) for k, v in options.items()}


def campaign_document(grid: Grid = FULL_GRID) -> dict[str, Any]:
    """The comparison's closed-loop runs as a campaign (``config/campaigns/peers.yaml``): one zipped group of
    axes, a point per case, plant, airspeed and controller, each flying alone with its tuned values."""
    axes: dict[str, list[Any]] = {k: [] for k in ("plant.aerodynamics", "plant.airspeed", *CASE_KEYS["regulator"],
                                                  "controllers", "active")}
    for case in grid.cases:
        for plant in grid.plants:
            for u in grid.airspeeds:
                for name in grid.names():
                    for key, value in {"plant.aerodynamics": plant, "plant.airspeed": u, **CASE_KEYS[case],
                                       "controllers": {slug(name): _relative(controller_options(case, plant, u,
                                                                                                name))},
                                       "active": slug(name)}.items():
                        axes[key].append(value)
    return {"name": "peers",
            "description": "Data-driven peers: every identified model flown by the same MPC, DeePC and the Volterra "
                           "MPC, at 4 airspeeds on both plants, regulator and tracking (report section peers).",
            "scenario": unsteady_plant.CASE_FILES["regulator"], "axes": axes, "combine": "zip",
            "metrics": ["pitch_rmse_deg", "control_effort_deg", "peak_pitch_deg", "suppressed", "diverged_at_s",
                        "solve_time_ms.median", "solve_time_ms.p99"],
            "plots": [{"y": "pitch_rmse_deg", "x": "plant.airspeed", "lines": "active"}]}


def write_campaign(path: str | None = None) -> str:
    """Write :func:`campaign_document` (with its header) to ``path`` (default :data:`CAMPAIGN_FILE`)."""
    path = path or _abs(CAMPAIGN_FILE)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("# The closed-loop runs of the report's \"Data-driven peers\" (aeroelastic report --only peers;\n"
                 "# docs/peers.md) as a campaign: each controller alone, with its tuned values\n"
                 "# (config/tuning/peers_tuned.yaml), on the shipped models and records (config/kernels/peers/).\n"
                 "#   .venv/bin/aeroelastic campaign config/campaigns/peers.yaml --jobs 2 --out runs/peers_campaign\n"
                 "# Written by `python -m aeroelastic_control.report.peers_cli campaign` (test_peers_report.py checks\n"
                 "# it is what that writes); the physical limits are the report's.\n")
        yaml.safe_dump(campaign_document(), fh, sort_keys=False, width=120, default_flow_style=None)
    return path
