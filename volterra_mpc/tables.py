"""The thesis's Volterra-MPC tables (4.17-4.22, 5.9-5.23) as data.

Each :class:`TableRow` holds one row's full configuration, read from the
table, its caption and the surrounding text (where the table itself leaves
a parameter out), and the thesis's printed pitch RMSE and control effort
(deg). Conventions common to all rows (the cases and metrics of
``docs/metrics.md``): dt = 0.01 s, flap limit
15 deg, no rate limit; regulator = 5 deg initial pitch, 10 s; tracking = 1
deg reference from rest, 8 s; ``first_node: hold``. w_alpha = 100, w_beta = 0
unless the row says otherwise (thesis §5.3.2).

Readings that are ours, not the thesis's (see each row's ``note``):

* Table 4.20 is titled "regulator case" but its numbers are those of the
  *tracking* case on the linear plant at 12.5 m/s (CE 2.25 deg is the
  steady flap for 1 deg of pitch, about 2.4 deg; a regulator from 5 deg
  cannot reach RMSE 0.188 since the first sample alone contributes 0.158):
  we run it as tracking, and it reproduces.
* Run lengths. The metrics of the chapter-4 tables at 6 m/s (4.17, 4.19,
  4.22) are over 6 s, not the 10 s / 8 s of the text: with 6 s every row
  reproduces within 0.005 deg, with 10 s / 8 s all are off by the same
  factor (1.29 and 1.15, the square roots of the length ratios of an error
  concentrated at the start). Likewise Tables 5.10, 5.12, 5.14 and 5.17
  (6 m/s tracking) are over 10 s and Table 5.15 over 8 s for both cases;
  Table 5.18 prints its lengths (10 s / 8 s).
* Table 4.22 is titled 12.5 m/s but repeats Table 4.19's numbers, plus a
  dT_D 0.05 row that matches 6 m/s linear tracking over 6 s: run as that.
* Table 5.17's w_alpha = 100 row equals Table 5.12's third-order
  dT_D = 0.25 row, so the table's printed 0.5 is read as 0.25.
* Tables 5.13-5.17 use the third-order model (the text: "the third-order
  nonlinear predictive model ... is implemented"); 5.18 uses it with the
  kernels padded to 4 s (§5.3.4: "padding is required for all cases").

:meth:`TableRow.scenario_dict` gives each row's scenario document; this
module is data only and imports nothing of the project. The report
(:mod:`aeroelastic_control.report.cases`) runs the rows and puts ours
beside theirs.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Iterable

REGULATOR, TRACKING = "regulator", "tracking"


@dataclass(frozen=True)
class TableRow:
    """One row of a thesis MPC table.

    Attributes
    ----------
    table:
        Thesis table number, e.g. ``"5.9"``.
    label:
        Short row label (unique within the table).
    airspeed:
        m/s.
    nonlinear:
        Nonlinear plant (chapter 5) or linear (chapter 4).
    case:
        ``"regulator"`` or ``"tracking"``.
    order, horizon, control_horizon, node_spacing, w_pitch, w_flap, pad_to:
        MPC options (s for times).
    duration:
        Length of the run the RMSE and CE are taken over, s; None for the
        standard 10 s regulator / 8 s tracking (see the module docstring for
        the tables that differ).
    thesis_rmse, thesis_ce:
        Printed pitch RMSE and control effort, deg.
    acceptance:
        True for the rows whose reproduction within 0.03 deg of pitch RMSE is
        required (the acceptance list of the reproduction tests).
    reproduces:
        False for rows known not to reproduce (our value is then pinned in the tests).
    note:
        Our reading of the row, where it is not plain.
    """

    table: str
    label: str
    airspeed: float
    nonlinear: bool
    case: str
    order: int
    horizon: float
    control_horizon: float
    node_spacing: float
    thesis_rmse: float
    thesis_ce: float
    w_pitch: float = 100.0
    w_flap: float = 0.0
    pad_to: float | None = None
    duration: float | None = None
    acceptance: bool = False
    reproduces: bool = True
    note: str = ""

    @property
    def run_duration(self) -> float:
        """Duration of the row's run, s."""
        if self.duration is not None:
            return float(self.duration)
        return 8.0 if self.case == TRACKING else 10.0

    @property
    def key(self) -> str:
        return f"{self.table}:{self.label}"

    def options(self, kernels: str = "exact") -> dict[str, Any]:
        """Scenario options of the ``volterra_mpc`` controller for this row."""
        return {"type": "volterra_mpc", "kernels": kernels, "order": self.order, "horizon": self.horizon,
                "control_horizon": self.control_horizon, "node_spacing": self.node_spacing,
                "w_pitch": self.w_pitch, "w_flap": self.w_flap, "first_node": "hold", "pad_to": self.pad_to,
                # Offline study (the thesis used fmincon offline): a generous
                # solve budget so that the numbers do not depend on machine load.
                "time_limit": 1.0}

    def kernel_file(self) -> str:
        """The shipped kernel file this row would use (``config/kernels/...``)."""
        speed = "u6" if math.isclose(self.airspeed, 6.0) else "u12p5"
        return os.path.join("config", "kernels", f"{speed}_order{self.order}.npz")

    def scenario_dict(self, kernels: str = "exact") -> dict[str, Any]:
        """The scenario document of this row.

        ``kernels`` is ``"exact"``, ``"files"`` (the shipped file of
        :meth:`kernel_file`, relative to the package root: build the scenario
        with ``base_dir=package_root()``) or a kernel file name.
        """
        if kernels == "files":
            kernels = self.kernel_file()
        tracking = self.case == TRACKING
        return {
            "name": f"thesis_table_{self.table}_{self.label}",
            "plant": {"airspeed": self.airspeed, "nonlinear": self.nonlinear, "dt": 0.01, "flap_limit_deg": 15.0,
                      "flap_rate_limit_deg_s": None},
            "initial_state": {"pitch_deg": 0.0 if tracking else 5.0},
            "duration": self.run_duration,
            "reference": [{"t": 0.0, "pitch_deg": 1.0 if tracking else 0.0}],
            "controllers": {"mpc": self.options(kernels)},
            "active": "mpc",
        }


def _thesis_rows() -> tuple[TableRow, ...]:
    rows: list[TableRow] = []
    add = rows.append
    # ---- chapter 4: linear plant, order 1, T_H 4, T_C 2
    for dtd, rm, ce in ((0.5, 0.797, 0.701), (0.25, 0.768, 1.258), (0.1, 0.755, 2.297)):
        add(TableRow("4.17", f"dTD{dtd:g}", 6.0, False, REGULATOR, 1, 4, 2, dtd, rm, ce, duration=6.0,
                     acceptance=True, note="metrics over 6 s, not 10 s (see module docstring)"))
    for dtd, rm, ce in ((1, 0.277, 6.301), (0.5, 0.242, 6.351), (0.25, 0.219, 6.384), (0.1, 0.179, 6.762)):
        add(TableRow("4.19", f"dTD{dtd:g}", 6.0, False, TRACKING, 1, 4, 2, dtd, rm, ce, duration=6.0,
                     acceptance=True, note="metrics over 6 s, not 8 s (see module docstring)"))
    for dtd, rm, ce in ((0.25, 0.188, 2.252), (0.1, 0.157, 2.324)):
        add(TableRow("4.20", f"dTD{dtd:g}", 12.5, False, TRACKING, 1, 4, 2, dtd, rm, ce, acceptance=True,
                     note="titled regulator, but the numbers are the tracking case (see module docstring)"))
    for dtd, rm, ce in ((0.25, 0.219, 6.384), (0.1, 0.179, 6.762), (0.05, 0.165, 6.959)):
        add(TableRow("4.22", f"dTD{dtd:g}", 6.0, False, TRACKING, 1, 4, 2, dtd, rm, ce, duration=6.0,
                     note="titled 12.5 m/s, but the numbers are 6 m/s linear tracking over 6 s (Table 4.19's)"))
    # ---- chapter 5, 6 m/s
    for dtd, rm, ce in ((1, 0.608, 0.160), (0.5, 0.596, 0.543), (0.25, 0.552, 0.975), (0.1, 0.553, 1.780)):
        add(TableRow("5.9", f"dTD{dtd:g}", 6.0, True, REGULATOR, 1, 4, 2, dtd, rm, ce, acceptance=True))
    for dtd, rm, ce in ((1, 0.223, 6.348), (0.5, 0.196, 6.413), (0.25, 0.181, 6.436), (0.1, 0.154, 6.646)):
        add(TableRow("5.10", f"dTD{dtd:g}", 6.0, True, TRACKING, 1, 4, 2, dtd, rm, ce, duration=10.0))
    for order, vals in ((2, ((1, 0.608, 0.180), (0.5, 0.596, 0.615), (0.25, 0.554, 1.037), (0.1, 0.554, 1.798))),
                        (3, ((1, 0.608, 0.180), (0.5, 0.596, 0.609), (0.25, 0.554, 1.034), (0.1, 0.554, 1.794)))):
        for dtd, rm, ce in vals:
            add(TableRow("5.11", f"o{order}_dTD{dtd:g}", 6.0, True, REGULATOR, order, 2, 2, dtd, rm, ce,
                         acceptance=order == 3 and dtd in (0.5, 0.25)))
    for order, vals in ((2, ((1, 0.213, 7.054), (0.5, 0.190, 7.139), (0.25, 0.175, 7.141), (0.1, 0.148, 7.314))),
                        (3, ((1, 0.212, 6.849), (0.5, 0.187, 6.914), (0.25, 0.171, 6.933), (0.1, 0.198, 7.687)))):
        for dtd, rm, ce in vals:
            add(TableRow("5.12", f"o{order}_dTD{dtd:g}", 6.0, True, TRACKING, order, 2, 2, dtd, rm, ce, duration=10.0,
                         reproduces=not (order == 3 and dtd == 0.1),
                         note="the thesis's o3 dT_D 0.1 run oscillated (its text); ours does not"
                         if order == 3 and dtd == 0.1 else ""))
    for tc, rm, ce in ((2, 0.596, 0.609), (1, 0.607, 0.069), (0.5, 0.595, 0.593)):
        add(TableRow("5.13", f"TC{tc:g}", 6.0, True, REGULATOR, 3, 2, tc, 0.5, rm, ce,
                     note="CE 0.069 at T_C 1 is out of line with the other rows" if tc == 1 else ""))
    for tc, rm, ce in ((2, 0.212, 6.849), (1, 0.211, 6.877), (0.5, 0.209, 6.697)):
        add(TableRow("5.14", f"TC{tc:g}", 6.0, True, TRACKING, 3, 2, tc, 1, rm, ce, duration=10.0))
    add(TableRow("5.15", "regulator_TH2", 6.0, True, REGULATOR, 3, 2, 2, 0.5, 0.666, 0.681, duration=8.0,
                 note="regulator metrics over 8 s here (5.11 gives 0.596 over 10 s)"))
    add(TableRow("5.15", "regulator_TH4_padded", 6.0, True, REGULATOR, 3, 4, 2, 0.5, 0.665, 0.662, pad_to=4.0,
                 duration=8.0))
    add(TableRow("5.15", "tracking_TH2", 6.0, True, TRACKING, 3, 2, 2, 1, 0.237, 6.801))
    add(TableRow("5.15", "tracking_TH4_padded", 6.0, True, TRACKING, 3, 4, 2, 1, 0.236, 6.839, pad_to=4.0))
    for wa, wb, rm, ce in ((100, 0, 0.596, 0.609), (90, 10, 0.604, 0.138), (80, 20, 0.606, 0.072)):
        add(TableRow("5.16", f"w{wa}_{wb}", 6.0, True, REGULATOR, 3, 2, 2, 0.5, rm, ce, w_pitch=wa, w_flap=wb))
    for wa, wb, rm, ce in ((100, 0, 0.171, 6.933), (90, 10, 0.853, 1.070), (80, 20, 0.925, 0.536),
                           (70, 30, 0.954, 0.327), (60, 40, 0.970, 0.219)):
        add(TableRow("5.17", f"w{wa}_{wb}", 6.0, True, TRACKING, 3, 2, 2, 0.25, rm, ce, w_pitch=wa, w_flap=wb,
                     duration=10.0,
                     note="printed dT_D 0.5; its w 100/0 row is 5.12's dT_D 0.25 row"))
    add(TableRow("5.18", "regulator", 6.0, True, REGULATOR, 3, 4, 0.5, 0.25, 0.552, 1.025, pad_to=4.0,
                 acceptance=True))
    add(TableRow("5.18", "tracking", 6.0, True, TRACKING, 3, 4, 0.5, 1, 0.235, 6.622, pad_to=4.0, acceptance=True))
    # ---- chapter 5, 12.5 m/s: order 1, T_H 4, T_C 2
    for dtd, rm, ce in ((0.25, 1.209, 0.605), (0.1, 0.604, 1.792), (0.05, 0.584, 2.865)):
        add(TableRow("5.20", f"dTD{dtd:g}", 12.5, True, REGULATOR, 1, 4, 2, dtd, rm, ce, acceptance=True))
    add(TableRow("5.21", "w90_10", 12.5, True, REGULATOR, 1, 4, 2, 0.1, 0.407, 1.429, w_pitch=90, w_flap=10,
                 reproduces=False,
                 note="does not reproduce (also not in the independent prototype); 0.407 is below the physical "
                      "limit 0.529 of this case"))
    add(TableRow("5.21", "w80_20", 12.5, True, REGULATOR, 1, 4, 2, 0.1, 0.583, 0.985, w_pitch=80, w_flap=20))
    for dtd, rm, ce in ((0.25, 0.193, 2.253), (0.1, 0.170, 2.322)):
        add(TableRow("5.23", f"dTD{dtd:g}", 12.5, True, TRACKING, 1, 4, 2, dtd, rm, ce, acceptance=True))
    return tuple(rows)


#: Every MPC row of the thesis, in table order.
ROWS: tuple[TableRow, ...] = _thesis_rows()


def rows(tables: Iterable[str] | None = None, *, acceptance_only: bool = False) -> list[TableRow]:
    """Rows of the given tables (all when None), optionally only the acceptance rows."""
    wanted = None if tables is None else set(tables)
    return [r for r in ROWS if (wanted is None or r.table in wanted) and (r.acceptance or not acceptance_only)]


def row(key: str) -> TableRow:
    """The row ``"table:label"``."""
    for r in ROWS:
        if r.key == key:
            return r
    raise KeyError(f"no thesis MPC row {key!r} (known: {', '.join(r.key for r in ROWS)})")
