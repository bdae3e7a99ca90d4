"""The same tuning budget for every controller of "Data-driven peers" (``aeroelastic tune``, docs/tuning.md).

One space file per controller family and case, shipped in ``config/tuning/``: ``peers_mpc_<case>.yaml`` for every
MPC (the Volterra MPC and the MPC on each peer model: ``w_flap``, ``w_plunge``, ``terminal_cost``) and
``peers_deepc_<case>.yaml`` for DeePC (``w_flap``, ``lambda_g``, ``lambda_y``, ``horizon``). Every controller gets
the same budget: :data:`TRIALS` trials of TPE seeded with :data:`SEED`, objective the pitch RMSE over the case's
physical limit, every trial a whole run of the case. Tuning every cell of the comparison (16 cases x 7
controllers) would take hours on the shared 2-core machine, so each controller is tuned at one condition,
:data:`TUNE_PLANT` at :data:`TUNE_AIRSPEED` m/s (above the flutter speed of both plants), regulator and tracking
apart, and its best values are applied at every airspeed and on both plants (``config/tuning/peers_tuned.yaml``,
read by :func:`tuned_values`).

``python -m aeroelastic_control.report.peers_cli fit`` writes the comparison's model files (the report fits a
missing one itself); ``... tune [--case C] [--controller NAME]`` runs ``aeroelastic tune`` for each controller
(scenarios in ``runs/peers_tune/``, one study directory each); ``... collect`` writes ``peers_tuned.yaml`` from the
studies' summaries; ``... campaign`` writes ``config/campaigns/peers.yaml`` (the comparison's runs).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import yaml

from aeroelastic_control.core.paths import package_root

#: The budget: trials per controller and case, the sampler and its seed.
TRIALS = 16
SEED = 0
SAMPLER = "tpe"
#: Where each controller is tuned.
TUNE_PLANT = "quasi_steady"
TUNE_AIRSPEED = 18.0
TUNED_FILE = os.path.join("config", "tuning", "peers_tuned.yaml")
TUNE_DIR = os.path.join("runs", "peers_tune")
#: The controller a tuning scenario flies (every space file names it).
FLOWN = "peer"


def space_file(case: str, name: str) -> str:
    """The space file of controller ``name``'s family for ``case`` (relative to the repository)."""
    family = "deepc" if name == "deepc" else "mpc"
    return os.path.join("config", "tuning", f"peers_{family}_{case}.yaml")


def _tuned_document() -> dict[str, Any]:
    path = os.path.join(str(package_root()), TUNED_FILE)
    if not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh) or {}


def tuned_values(case: str, name: str) -> dict[str, Any]:
    """The tuned option values of controller ``name`` for ``case`` ({} when it was not tuned)."""
    return dict(((_tuned_document().get("cases") or {}).get(case) or {}).get(name) or {})


def tuned_summary() -> dict[str, Any]:
    """The tuned file's budget and per-study best values (``budget``, ``best``)."""
    doc = _tuned_document()
    return {"budget": doc.get("budget") or {}, "best": doc.get("best") or {}}


# ---------------------------------------------------------------------------- the driver
def _slug(name: str) -> str:
    return name.replace(" ", "_")


def tuning_scenario(case: str, name: str) -> str:
    """Write the tuning scenario of ``name`` for ``case`` (the controller as ``peer``, untuned); its path."""
    from aeroelastic_control.report import peers  # the study module imports this one

    doc = peers.case_document(case, TUNE_PLANT, TUNE_AIRSPEED)
    options = peers.controller_options(case, TUNE_PLANT, TUNE_AIRSPEED, name, tuned=False)
    if "kernels" in options:
        options["kernels"] = os.path.join(str(package_root()), options["kernels"])
    if name != "deepc":
        options.setdefault("w_plunge", 0.0)
    doc.update(name=f"peers_tune_{case}_{_slug(name)}", controllers={FLOWN: options}, active=FLOWN, switches=[])
    out = os.path.join(str(package_root()), TUNE_DIR, "scenarios", f"{case}_{_slug(name)}.yaml")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    return out


def tune(case: str, name: str) -> int:
    """``aeroelastic tune`` of one controller and case (its summary as ``summary.json`` in the study)."""
    root = str(package_root())
    out = os.path.join(root, TUNE_DIR, f"{case}_{_slug(name)}")
    command = [os.path.join(os.path.dirname(sys.executable), "aeroelastic"), "tune", tuning_scenario(case, name),
               "--space", os.path.join(root, space_file(case, name)), "--trials", str(TRIALS), "--seed", str(SEED),
               "--sampler", SAMPLER, "--out", out, "--json"] + (["--resume"] if os.path.isdir(out) else [])
    print(" ".join(command), flush=True)
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode == 0:
        with open(os.path.join(out, "summary.json"), "w", encoding="utf-8") as fh:
            fh.write(done.stdout)
    print(f"{case} {name}: exit {done.returncode} {done.stderr[-300:]}", flush=True)
    return done.returncode


def collect() -> dict[str, Any]:
    """``peers_tuned.yaml`` from every study's summary; a controller without a study here keeps the values the
    shipped file has for it (the studies live under ``runs/``, which a clone does not have: re-tuning one controller
    must not untune the others), and one without either is left out (untuned)."""
    from aeroelastic_control.report import peers  # the study module imports this one

    shipped = _tuned_document()
    budget = {"trials": TRIALS, "sampler": SAMPLER, "seed": SEED, "plant": TUNE_PLANT, "airspeed": TUNE_AIRSPEED,
              "objective": "ratio_to_limit"}
    same_budget = shipped.get("budget") == budget
    cases: dict[str, dict[str, Any]] = dict(shipped.get("cases") or {}) if same_budget else {}
    best: dict[str, dict[str, Any]] = dict(shipped.get("best") or {}) if same_budget else {}
    for case in peers.CASES:
        for name in peers.controllers():
            path = os.path.join(str(package_root()), TUNE_DIR, f"{case}_{_slug(name)}", "summary.json")
            if not os.path.isfile(path):
                continue
            with open(path, encoding="utf-8") as fh:
                summary = json.load(fh)
            prefix = f"controllers.{FLOWN}."
            cases.setdefault(case, {})[name] = {k[len(prefix):]: v for k, v in summary["best_params"].items()}
            best.setdefault(case, {})[name] = {"ratio_to_limit": round(float(summary["best_value"]), 6),
                                               "trial": summary["best_trial"], "statuses": summary["statuses"]}
    doc = {"budget": budget, "cases": cases, "best": best}
    with open(os.path.join(str(package_root()), TUNED_FILE), "w", encoding="utf-8") as fh:
        fh.write("# Written by `python -m aeroelastic_control.report.peers_cli collect` from the studies of\n"
                 "# `... peer_tuning tune` (aeroelastic tune, the space files config/tuning/peers_*.yaml): the\n"
                 "# best values of each controller of the report's \"Data-driven peers\", by case.\n")
        yaml.safe_dump(doc, fh, sort_keys=False)
    return doc
