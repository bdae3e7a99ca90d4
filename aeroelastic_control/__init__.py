"""Flutter suppression of a pitch-plunge aeroelastic wing section: scenarios, runs, bags, limits, campaigns.

The Python API (:mod:`aeroelastic_control.api`, docs/api.md) is exported here::

    from aeroelastic_control import load_scenario, run
    result = run(load_scenario("config/scenarios/demo_switch.yaml"))
    result.metrics["pitch_rmse_deg"]

Importing the package is cheap: it loads nothing of the project, nor numpy, ROS or matplotlib, until one of the
API's names is first used (:func:`__getattr__`, PEP 562). The API's names win over the submodules of the same
name: ``aeroelastic_control.studies.campaign_spec`` and ``aeroelastic_control.studies.physical_limit`` are the API's functions; their
modules are imported by name (``from aeroelastic_control.studies.campaign_spec import load_campaign``).
"""

import importlib

__version__ = "0.1.0"

API = ("CampaignOutcome", "ConfigError", "DataError", "IdentificationResult", "IdentifyOutcome", "LimitResult",
       "RunResult", "Scenario", "analyze",
       "as_scenario", "campaign", "flutter_speed", "identify", "load_scenario", "physical_limit", "run")
"""The API's public names, all from :mod:`aeroelastic_control.api` (loaded on first use)."""

__all__ = ["__version__", *API]


def __getattr__(name: str):
    """The API's names, loaded from :mod:`aeroelastic_control.api` on first use (every one at once)."""
    if name not in API:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    api = importlib.import_module(f"{__name__}.api")
    globals().update({key: getattr(api, key) for key in API})
    return globals()[name]


def __dir__() -> list[str]:
    return sorted({*globals(), *API})
