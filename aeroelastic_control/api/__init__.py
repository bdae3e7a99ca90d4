"""The Python API: what the ``aeroelastic`` command line does, as functions for scripts and notebooks.

In the style of python-control: plain functions on plain data, numpy arrays in and out, every name
exported from the package itself (``import aeroelastic_control`` stays cheap: the names load on first use)::

    from aeroelastic_control import load_scenario, run
    scenario = load_scenario("config/scenarios/demo_switch.yaml", set={"duration": 5.0})
    result = run(scenario)
    result.metrics["pitch_rmse_deg"]         # the same dict as `aeroelastic run --json`
    result.pitch_deg, result.flap_deg         # numpy arrays
    result.to_csv("demo.csv"); result.plot("demo.png")

Every function is the core the command line runs (``run --in-process``, ``analyze``, ``limit``, ``identify``,
``modes``, ``campaign``), so the numbers are those of the commands, to the last digit. Bad input raises
:class:`~aeroelastic_control.core.errors.ConfigError` (a bad bag :class:`~aeroelastic_control.core.errors.DataError`),
whose one-line message names the key, as the command line prints it. Units: SI and radians in the arrays
(``states``, ``flap``, ``reference``), degrees where a name says ``_deg``.

May import: the base, the plant, the numeric packages, :mod:`~aeroelastic_control.simulation`,
:mod:`~aeroelastic_control.analysis`, :mod:`~aeroelastic_control.bag` and :mod:`~aeroelastic_control.studies`.
No ROS: a ROS run is the command line's (``aeroelastic run --ros``).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from aeroelastic_control.studies.campaign_spec import campaign_from_dict, load_campaign
from aeroelastic_control.studies.campaign_engine import require_dask, start_workers
from aeroelastic_control.studies.campaign import CampaignOutcome, run_campaign
from aeroelastic_control.core.errors import ConfigError, DataError
from aeroelastic_control.core.run_status import exit_code
from aeroelastic_control.studies.physical_limit import LimitResult, LimitSettings, limit_of_scenario
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.result import write_trajectory_csv
from aeroelastic_control.simulation.scenario import Scenario, load_document, set_key
from aeroelastic_sim.model import PlantParameters
from aeroelastic_sim.model import flutter_speed as linear_flutter_speed
from aeroelastic_control.studies.identify import IdentifyOutcome, IdentifySettings, identify_model
from volterra_mpc.identification import IdentificationResult

ScenarioLike = Scenario | str | os.PathLike | Mapping[str, Any]
"""What every function that takes a scenario accepts: a :class:`Scenario`, a scenario file, or a document."""


# --------------------------------------------------------------------------- scenarios
def load_scenario(source: str | os.PathLike | Mapping[str, Any], *, set: Mapping[str, Any] | None = None,
                  base_dir: str | os.PathLike | None = None, **overrides: Any) -> Scenario:
    """Read and validate a scenario, with keys overridden.

    Parameters
    ----------
    source : str, os.PathLike or mapping
        A scenario file (YAML, ``docs/`` and ``config/scenarios/``), or a scenario document as a dict (copied,
        never changed).
    set : mapping, optional
        Dotted scenario keys and their values, as ``aeroelastic run --set key=value`` with the value already
        parsed: ``set={"plant.airspeed": 11.0, "controllers.mpc.weights.r": 0.1, "switches.0.t": 2.0}``
        (list items by index; missing mappings are made).
    base_dir : str or os.PathLike, optional
        Directory that relative file names of a document (kernels, LQR gains) are resolved against; default:
        the scenario file's directory, or the working directory for a document.
    **overrides
        More keys, applied after ``set``: top-level keys as keywords (``duration=2.0``), dotted keys through a
        dict (``**{"plant.airspeed": 11.0}``).

    Returns
    -------
    Scenario
        The validated scenario (``scenario.raw`` is the document after the overrides).

    Raises
    ------
    ConfigError
        A missing or unreadable file, an unknown key, a wrong type or an out-of-range value; the message
        starts with the key's dotted path.

    Examples
    --------
    >>> s = load_scenario("config/scenarios/demo_switch.yaml", set={"duration": 2.0})
    >>> s.duration
    2.0
    """
    if isinstance(source, Mapping):
        doc = copy.deepcopy(dict(source))
        where = os.fspath(base_dir) if base_dir is not None else "."
    elif isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        doc = load_document(path)
        where = os.fspath(base_dir) if base_dir is not None else os.path.dirname(os.path.abspath(path))
    else:
        raise ConfigError(f"scenario: expected a file name or a mapping, got {type(source).__name__}")
    if set is not None and not isinstance(set, Mapping):
        raise ConfigError(f"set: expected a mapping of dotted keys to values, got {type(set).__name__}")
    for key, value in [*(set or {}).items(), *overrides.items()]:
        set_key(doc, str(key), copy.deepcopy(value))
    return Scenario.from_dict(doc, base_dir=where)


def as_scenario(scenario: ScenarioLike) -> Scenario:
    """``scenario`` itself when it is a :class:`Scenario`, else :func:`load_scenario` of it."""
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


# --------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunResult:
    """A closed-loop run, simulated in process (:func:`run`) or rebuilt from a bag (:func:`analyze`).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times, s, shape (n + 1,).
    states : numpy.ndarray
        States ``[plunge m, pitch rad, plunge rate m/s, pitch rate rad/s]``, shape (n + 1, 4).
    flap : numpy.ndarray
        Flap applied over each step, rad, shape (n,).
    command : numpy.ndarray
        Flap commanded over each step, rad, shape (n,) (before the actuator's limits).
    reference : numpy.ndarray
        Pitch reference at each sample, rad, shape (n + 1,).
    active : list of str
        Controller whose command was applied at each step (``open_loop`` where none), length n.
    metrics : dict
        The metrics, a plain dict with the keys of ``aeroelastic run --json`` (``pitch_rmse_deg``,
        ``control_effort_deg``, ``segments``, ``status``, ...); from a bag, those of ``analyze --json``.
    status : str
        How the run ended: ``completed``, ``diverged``, ``interrupted``, ``failed`` or ``unknown``.
    source : str
        ``"in-process"``, or the bag's path.
    raw : object
        The underlying result (:class:`aeroelastic_control.simulation.result.RunResult` or
        :class:`aeroelastic_control.analysis.bag_analysis.BagRun`), with everything else a run records.
    """

    t: np.ndarray
    states: np.ndarray
    flap: np.ndarray
    command: np.ndarray
    reference: np.ndarray
    active: list[str]
    metrics: dict[str, Any]
    status: str
    source: str
    raw: Any = field(repr=False)

    @classmethod
    def of(cls, raw: Any, source: str) -> "RunResult":
        """The API's view of a runner result or a bag run (``raw``)."""
        return cls(np.asarray(raw.t), np.asarray(raw.states), np.asarray(raw.flap), np.asarray(raw.command),
                   np.asarray(raw.reference), list(raw.active), raw.to_json(), raw.status, source, raw)

    @property
    def pitch_deg(self) -> np.ndarray:
        """Pitch at each sample, deg, shape (n + 1,)."""
        return np.degrees(self.states[:, 1])

    @property
    def plunge(self) -> np.ndarray:
        """Plunge at each sample, m, shape (n + 1,)."""
        return self.states[:, 0]

    @property
    def flap_deg(self) -> np.ndarray:
        """Flap applied over each step, deg, shape (n,)."""
        return np.degrees(self.flap)

    @property
    def reference_deg(self) -> np.ndarray:
        """Pitch reference at each sample, deg, shape (n + 1,)."""
        return np.degrees(self.reference)

    @property
    def exit_code(self) -> int:
        """The exit code the command line gives this run (0 completed, 3 diverged, 1 failed, 130 interrupted)."""
        return exit_code(self.status)

    def to_csv(self, path: str | os.PathLike) -> str:
        """Write the trajectory as CSV, the file of ``aeroelastic run --trajectory``; returns ``path``.

        One row per sample: ``t, plunge, pitch_deg, plunge_rate, pitch_rate_deg_s, flap_deg, pitch_ref_deg,
        controller`` (flap and controller of the step that follows; empty on the last sample).
        """
        write_trajectory_csv(self.raw, os.fspath(path))
        return os.fspath(path)

    def plot(self, path: str | os.PathLike | None = None, *, title: str | None = None) -> Any:
        """Pitch, reference and flap against time, controller segments shaded (the plot of ``analyze --plot``).

        Parameters
        ----------
        path : str or os.PathLike, optional
            Write the figure there (the extension selects the format) and return the path; when None, return
            the matplotlib figure instead (to show in a notebook or change).
        title : str, optional
            The figure's title; default: the pitch RMSE and control effort.
        """
        # matplotlib: an optional heavy dependency, loaded only when a figure is drawn
        from aeroelastic_control.analysis.bag_analysis import plot_run, run_figure

        if path is None:
            return run_figure(self.raw, title=title)
        plot_run(self.raw, path, title=title)
        return os.fspath(path)


def run(scenario: ScenarioLike, *, progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Simulate a scenario in this process: the plant and its controllers in one loop (``run --in-process``).

    Parameters
    ----------
    scenario : Scenario, str, os.PathLike or mapping
        The scenario, or what :func:`load_scenario` reads.
    progress : callable, optional
        Called as ``progress(k, n)`` about every 1 % of the run.

    Returns
    -------
    RunResult
        The trajectory and the metrics of ``aeroelastic run --json``. A diverged run stops there; Ctrl-C stops
        the run and returns what was simulated (status ``interrupted``).

    Examples
    --------
    >>> r = run(load_scenario("config/scenarios/demo_switch.yaml"))
    >>> round(r.metrics["pitch_rmse_deg"], 4)
    0.4445
    """
    return RunResult.of(run_in_process(as_scenario(scenario), progress=progress), "in-process")


def analyze(bag: str | os.PathLike) -> RunResult:
    """Rebuild a recorded run from a bag and compute its metrics (``aeroelastic analyze``).

    Parameters
    ----------
    bag : str or os.PathLike
        A bag directory (with or without ``metadata.yaml``) or an ``.mcap`` file.

    Returns
    -------
    RunResult
        The same type as :func:`run`; ``metrics`` holds the keys of ``analyze --json`` (those of ``run --json``
        and the bag's health: fallbacks, lost messages, latencies), ``raw.problems`` the bag's damage.

    Raises
    ------
    DataError
        The bag cannot be read or holds no run.
    """
    # the bag reader: loaded only when a bag is read
    from aeroelastic_control.analysis.bag_analysis import analyze_bag

    raw = analyze_bag(os.fspath(bag))
    return RunResult.of(raw, str(raw.path))


# --------------------------------------------------------------------------- limits, plant, kernels
def physical_limit(scenario: ScenarioLike, *, max_iterations: int = 60,
                   progress: Callable[[str], None] | None = None, time_limit_s: float | None = None) -> LimitResult:
    """The best pitch RMSE any controller could reach on a scenario's case (``aeroelastic limit``).

    Whole-run optimal control of the exact plant (sequential QPs in OSQP) with the scenario's plant, initial
    state, reference, flap and rate limits and known gust; its controllers play no part.

    Parameters
    ----------
    scenario : Scenario, str, os.PathLike or mapping
        The scenario, or what :func:`load_scenario` reads.
    max_iterations : int, default 60
        Most sequential-QP iterations.
    progress : callable, optional
        Called with one line per iteration.
    time_limit_s : float, optional
        Stop the iterations (not converged) after this long, s.

    Returns
    -------
    LimitResult
        ``pitch_rmse_deg`` (the limit), ``control_effort_deg``, ``flap`` (rad, per step), ``states``,
        ``iterations`` and ``converged`` (when False the figure is an upper bound of the limit), ``status``
        (``optimal``, ``not_converged`` or ``infeasible``: then ``infeasible`` says why, the figures are NaN);
        ``to_json()`` gives the keys of ``limit --json``.
    """
    settings = LimitSettings(max_iterations=max_iterations, time_limit_s=time_limit_s)
    return limit_of_scenario(as_scenario(scenario), settings, progress=progress or (lambda _: None))


def _plant_parameters(plant: ScenarioLike | PlantParameters | None, overrides: Mapping[str, Any]) -> PlantParameters:
    """The plant parameters of ``plant`` (a scenario's, a set, or the defaults), with ``overrides``."""
    if plant is None:
        params = PlantParameters()
    elif isinstance(plant, PlantParameters):
        params = plant
    else:
        params = as_scenario(plant).plant.params
    return PlantParameters.from_overrides(overrides, base=params, path="params") if overrides else params


def flutter_speed(plant: ScenarioLike | PlantParameters | None = None, **params: Any) -> float:
    """The linear flutter speed, m/s: the first airspeed where the linearised plant turns unstable.

    The figure of ``aeroelastic modes`` (an eigenvalue scan on a 0.05 m/s grid, then bisection).

    Parameters
    ----------
    plant : Scenario, str, os.PathLike, mapping or PlantParameters, optional
        Whose plant: a scenario (its ``plant.params``), a parameter set, or None for the default plant.
    **params
        Plant parameters to override, by name, as ``modes --param NAME=VALUE`` (e.g. ``c_alpha=0.18``).

    Returns
    -------
    float
        The flutter speed, m/s.

    Raises
    ------
    ConfigError
        An unknown parameter, or a plant that is stable up to 40 m/s.

    Examples
    --------
    >>> round(flutter_speed(), 2)
    12.37
    """
    return linear_flutter_speed(_plant_parameters(plant, params))


def identify(airspeed: float | None = None, order: int | None = None, *, model: str = "volterra",
             memory_s: tuple[float, ...] | None = None, quick: bool = False, seed: int = 0,
             plant: ScenarioLike | PlantParameters | None = None, out: str | os.PathLike | None = None,
             overwrite: bool = False, closed_loop: bool | str | os.PathLike = False,
             from_bag: str | os.PathLike | list | tuple | None = None, v0_from: str | os.PathLike | None = None,
             aerodynamics: str | None = None, excitation_deg: float | None = None, degree: int | None = None,
             observables: str | None = None, centers: int | None = None, lags: tuple[int, int, int] | None = None,
             terms: int | None = None, record_s: float | None = None,
             progress: Callable[[str], None] | None = None) -> IdentifyOutcome:
    """Identify a model of the plant, as ``aeroelastic identify`` does, for every model type.

    Volterra kernels (``model="volterra"``) in open loop from simulated runs, in closed loop under a
    stabilising controller (``closed_loop``: needed above the flutter speed), or fitted to recorded bags
    (``from_bag``); or a peer's model (``subspace``, ``koopman``, ``sindy``, ``narx``) or DeePC's data record
    (``deepc``). The command line runs the same core
    (:func:`aeroelastic_control.studies.identify.identify_model`), so the file and the report are the
    command's.

    Parameters
    ----------
    airspeed : float, optional
        Free-stream velocity, m/s (``--airspeed``); optional with bags or a closed-loop scenario that give it.
    order : {1, 2, 3}, optional
        Highest Volterra order (required for ``model="volterra"``).
    model : {"volterra", "subspace", "koopman", "sindy", "narx", "deepc"}, default "volterra"
        What to identify (``--model``).
    memory_s : tuple of float, optional
        Memory of V0..V{order}, s (``order + 1`` values; in closed loop one value, the window).
    quick, seed : bool, int, default False, 0
        A quarter of the training data (for trying things); the seed of the training draws.
    plant : Scenario, str, os.PathLike, mapping or PlantParameters, optional
        Whose plant parameters, for open-loop Volterra identification (default: the default plant; closed loop
        takes the scenario's).
    out : str or os.PathLike, optional
        Also write the file there (``.npz``: the kernel set, the peer's model, or DeePC's record).
    overwrite : bool, default False
        Replace an existing ``out`` (``--force``).
    closed_loop : bool, str or os.PathLike, default False
        ``True``: closed loop under an LQR designed at ``airspeed``; a scenario file: under its active
        controller (its plant and dt) (``--closed-loop [SCENARIO]``).
    from_bag, v0_from : str, os.PathLike (from_bag: or a list of them), optional
        Fit to recorded runs instead (``--from-bag``; one bag for a peer); with them, V0 from this kernel file.
    aerodynamics : {"quasi_steady", "wagner"}, optional
        The plant identified (``--aerodynamics``).
    excitation_deg : float, optional
        Peak of the closed-loop excitation, or of a peer's open-loop record, deg.
    degree, observables, centers, record_s, lags, terms : optional
        The peers' options (``--degree``, ``--observables``, ``--centers``, ``--record-s``; narx: ``--lags`` as a
        tuple (pitch, plunge, flap), ``--terms``).
    progress : callable, optional
        Called with one line per stage (default: silent).

    Returns
    -------
    IdentifyOutcome
        ``result`` (for ``volterra`` an ``IdentificationResult``, also as ``.kernels``), ``report`` (the dict of
        ``identify --json``) and ``airspeed``.

    Raises
    ------
    ConfigError
        A bad or missing option (an order outside 1-3, open-loop identification above the flutter speed, an ``out``
        that exists without ``overwrite``, an option of another model type, ...): one line, naming the keyword.
    DataError
        A bag that cannot be read.
    """
    paths = None if from_bag is None else tuple(
        os.fspath(p) for p in ([from_bag] if isinstance(from_bag, (str, os.PathLike)) else from_bag))
    settings = IdentifySettings(
        model=model, airspeed=airspeed, order=order, degree=degree, observables=observables, centers=centers,
        lags=lags, terms=terms, record_s=record_s, memory=None if memory_s is None else tuple(memory_s),
        out=None if out is None else os.fspath(out), force=overwrite, quick=quick, seed=seed, from_bag=paths,
        v0_from=None if v0_from is None else os.fspath(v0_from),
        closed_loop=(None if closed_loop is False else "" if closed_loop is True else os.fspath(closed_loop)),
        aerodynamics=aerodynamics, excitation_deg=excitation_deg,
        params=None if plant is None else _plant_parameters(plant, {}), progress=progress or (lambda _: None))
    try:
        return identify_model(settings)
    except ConfigError as exc:
        raise ConfigError(_keyword_message(str(exc))) from None


#: The command's flags that are not the API's keywords spelt with ``_``.
_KEYWORDS = {"--memory": "memory_s", "--force": "overwrite", "--params": "plant"}


def _keyword_message(message: str) -> str:
    """The command's one-line message with the flag it starts with spelt as the API's keyword."""
    flag = message.split(":", 1)[0].split(" ", 1)[0]
    if not flag.startswith("--"):
        return message
    keyword = _KEYWORDS.get(flag, flag[2:].replace("-", "_"))
    return keyword + message[len(flag):].replace("add --force", "pass overwrite=True")


# --------------------------------------------------------------------------- campaigns
def campaign(spec: str | os.PathLike | Mapping[str, Any], out: str | os.PathLike, *, jobs: int = 1,
             scheduler: str | None = None, resume: bool = False, command: str = "") -> CampaignOutcome:
    """Run a sweep or Monte Carlo study of closed-loop runs (``aeroelastic campaign``; docs/campaigns.md).

    Parameters
    ----------
    spec : str, os.PathLike or mapping
        A campaign file, or a campaign document (its ``scenario`` resolved against the working directory).
    out : str or os.PathLike
        Output directory: ``results.parquet`` (one row per run), ``summary.md``, the plots and a journal.
    jobs : int, default 1
        1: every run in this process; N > 1: a local Dask cluster of N worker processes (needs the
        ``campaign`` extra).
    scheduler : str, optional
        A running Dask scheduler's address instead (``tcp://host:8786``).
    resume : bool, default False
        Skip the runs ``out`` holds already, run the rest.
    command : str, default ""
        The command line to write into ``summary.md`` (what ``aeroelastic campaign`` passes).

    Returns
    -------
    CampaignOutcome
        ``rows`` (one dict per run: the axes' values, ``status`` and the metrics), ``total``, ``ran``,
        ``interrupted``, ``files``.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs: must be a positive integer, got {jobs!r}")
    require_dask(jobs, scheduler)
    start_workers(jobs, scheduler)
    parsed = campaign_from_dict(copy.deepcopy(dict(spec))) if isinstance(spec, Mapping) else \
        load_campaign(os.fspath(spec))
    return run_campaign(parsed, os.fspath(out), jobs=jobs, scheduler=scheduler, resume=resume, command=command)


__all__ = ["CampaignOutcome", "ConfigError", "DataError", "IdentificationResult", "IdentifyOutcome", "LimitResult",
           "RunResult", "Scenario", "analyze",
           "as_scenario", "campaign", "flutter_speed", "identify", "load_scenario", "physical_limit", "run"]
