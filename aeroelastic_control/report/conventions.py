"""The conventions every run of the report shares, and the line that splits its Markdown.

The cases and metrics are those of ``docs/metrics.md`` (dt 0.01 s, pitch
RMSE over every state sample, control effort = RMS of the applied flap, both
in degrees); these constants fix what that page leaves to each study.
"""

from __future__ import annotations

#: Line that separates the compared (deterministic) part of the report from the timing part.
TIMING_MARKER = "<!-- timing: everything below this line is wall-clock and not compared by test/test_report.py -->"

#: Flap saturation of every run, deg (the default of docs/metrics.md; the thesis prints none).
FLAP_LIMIT_DEG = 15.0

#: Solve budget of every MPC run in the report, s (offline: never reached, so the numbers do not depend on load).
MPC_TIME_LIMIT_S = 1.0

#: Tolerance on pitch RMSE, deg, within which a thesis row counts as reproduced.
REPRODUCE_TOL_DEG = 0.03

#: Physical limits (docs/metrics.md): whole-run optimal control on the exact plant, |beta| <= 15 deg, deg. Quoted:
#: the report computes them each run (report/limits.py, ``aeroelastic limit``) and prints the computed values; these
#: are the fallback of a caller that computes none and what the computation reproduces (to the printed digits).
PHYSICAL_LIMIT_DEG = {"u6_regulator": 0.526, "u6_tracking": 0.135, "u12p5_regulator": 0.529,
                      "u12p5_tracking": 0.117}

#: Physical-limit reference points of the flight envelope (``aeroelastic envelope`` and the report's "Beyond the
#: thesis: the flight envelope"): pitch RMSE, deg, by airspeed (m/s), per flap-rate limit (deg/s; None: no rate
#: limit). Provenance: computed earlier in this project as PHYSICAL_LIMIT_DEG is (docs/metrics.md):
#: whole-run optimal control on the exact nonlinear plant, |beta| <= 15 deg, 5 deg initial pitch, reference 0,
#: 10 s at dt 0.01 s, with the RMSE metric itself as the cost; nothing can do better on those runs. 6 and 12.5 m/s
#: are the thesis cases' regulator limits above. Quoted as PHYSICAL_LIMIT_DEG is: the report and ``aeroelastic
#: envelope`` compute the points (report/limits.py); a point the computation cannot reach keeps its quoted value,
#: and the report says so. 30 m/s under the rate limit was such a point (IPOPT's 1.42146, quoted 1.421) until
#: multiple shooting computed it (``aeroelastic limit config/scenarios/envelope_u30_regulator.yaml --set
#: plant.flap_rate_limit_deg_s=100``: 1.4215108, IPOPT with exact bounds the same; its default relaxes each bound
#: by 1e-8, hence 1.42146): 1.422 to the printed digits.
ENVELOPE_PHYSICAL_LIMIT_DEG: dict[float | None, dict[float, float]] = {
    None: {6.0: PHYSICAL_LIMIT_DEG["u6_regulator"], 12.5: PHYSICAL_LIMIT_DEG["u12p5_regulator"], 18.0: 0.551,
           25.0: 0.604, 30.0: 0.670, 40.0: 0.959},
    100.0: {12.5: 0.561, 18.0: 0.610, 25.0: 0.736, 30.0: 1.422},
}
