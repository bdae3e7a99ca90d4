"""The structure of the report: every section (a thesis table or a part of ours), its rows and its cases.

:class:`Plan` is built once from the thesis's rows (:mod:`lqr_baseline.study`,
:mod:`volterra_mpc.tables`) and the layout data of
:mod:`aeroelastic_control.report.thesis`; it runs nothing. Each
:class:`Row` holds the thesis's numbers, the configuration in words and the
key of the :class:`~aeroelastic_control.report.cases.Case` that gives ours.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Sequence

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.paths import package_root
from aeroelastic_control.report import thesis
from aeroelastic_control.report.cases import Case
from aeroelastic_control.report.conventions import FLAP_LIMIT_DEG, MPC_TIME_LIMIT_S
from aeroelastic_control.report.peers import SECTION_ID as PEERS_ID
from aeroelastic_control.report.peers import TITLE as PEERS_TITLE
from aeroelastic_control.report.unsteady_plant import SECTION_ID as UNSTEADY_ID
from aeroelastic_control.report.unsteady_plant import TITLE as UNSTEADY_TITLE
from aeroelastic_control.report.where_mpc_wins import SECTION_ID as WINS_ID
from aeroelastic_control.report.where_mpc_wins import TITLE as WINS_TITLE
from aeroelastic_control.report.describe import (describe_lqr, describe_mpc, describe_open_loop, describe_plant,
                                                 describe_run, short_number)
from aeroelastic_control.simulation.scenario import load_document
from aeroelastic_control.studies.tune_record import TuneResult, shipped_result
from lqr_baseline.study import THESIS_TABLES, ThesisRow
from volterra_mpc import tables


@dataclass
class Row:
    """One row of a report table: the thesis's numbers and the case that gives ours."""

    label: str
    config: str
    thesis_rmse: float | None
    thesis_ce: float | None
    case: str
    exact_case: str | None = None
    note: str = ""
    reproduces_expected: bool = True
    quoted_from: str = ""
    """For comparison tables: the table row this one quotes."""


@dataclass
class Section:
    """A thesis table (or another part of the report) with its rows and figure."""

    id: str
    title: str
    chapter: str
    rows: list[Row]
    note: str = ""
    figure: str | None = None
    figure_title: str = ""
    figure_rows: list[tuple[str, str]] = field(default_factory=list)
    """(legend label, case key) drawn on the figure."""
    counterpart: str = ""
    """The thesis figures this one corresponds to."""
    exact_column: bool = False
    extra_figures: list[tuple[str, str]] = field(default_factory=list)
    """(file, caption) of further figures of the section."""


def table_figure(table: str) -> str:
    """File name of a thesis table's figure: ``fig_table_5_9.png``."""
    return f"fig_table_{table.replace('.', '_')}.png"


def mpc_cost(r: tables.TableRow) -> float:
    """Rough run time of a thesis MPC row, s (finer node spacing, longer runs cost more)."""
    return 0.05 + 0.02 * r.run_duration / max(r.node_spacing, 0.05) * (1.0 if r.order == 1 else 0.5)


def quote_row(source: Section, label: str, new_label: str) -> Row:
    """A comparison table's row that quotes row ``label`` of table ``source``, renamed ``new_label``."""
    src = next(r for r in source.rows if r.label == label)
    return Row(new_label, src.config, src.thesis_rmse, src.thesis_ce, src.case, exact_case=src.exact_case,
               note=src.note, reproduces_expected=src.reproduces_expected, quoted_from=f"Table {source.id} {label}")


def tuned_studies() -> dict[str, tuple[TuneResult, TuneResult]]:
    """The shipped tune studies of the four cases of "Beyond the thesis": ``config/tuning/results/mpc_<case>/``
    and ``lqr_<case>/`` (:mod:`aeroelastic_control.studies.tune_record`), by case name."""
    return {name: (shipped_result(f"mpc_{name}"), shipped_result(f"lqr_{name}")) for name in thesis.CASE_TITLES}


class Plan:
    """Every case and section of the report, built once; selection by section id.

    Attributes
    ----------
    cases:
        Every case by key, in the order they were added.
    sections:
        Every section, in report order.
    best_docs:
        Scenario documents of our best MPC designs (the shipped tune studies' best), by case name
        (``u6_regulator``, ...).
    tuned:
        The shipped tune studies of each case (:func:`tuned_studies`): ``(MPC study, LQR study)`` by case name.
    order_docs:
        Scenario documents of the order 1 / order 2 kernel comparison, by case key.
    """

    def __init__(self) -> None:
        self.cases: dict[str, Case] = {}
        self.sections: list[Section] = []
        self.best_docs: dict[str, dict[str, Any]] = {}
        self.tuned: dict[str, tuple[TuneResult, TuneResult]] = {}
        self._tuned_error: ConfigError | None = None
        self.order_docs: dict[str, dict[str, Any]] = {}
        self._open_loop_section()
        self._kernel_section()
        lqr = self._lqr_sections()
        mpc = self._mpc_sections()
        comparisons = self._comparison_sections(lqr, mpc)
        every = {**lqr, **mpc, **comparisons}
        self.sections += [every[t] for t in thesis.TABLE_ORDER]
        self._beyond_section()
        self.sections.append(Section("envelope", "Beyond the thesis: the flight envelope", "beyond", []))
        self.sections.append(Section(WINS_ID, WINS_TITLE, "beyond", []))
        self.sections.append(Section(UNSTEADY_ID, UNSTEADY_TITLE, "beyond", []))
        self.sections.append(Section(PEERS_ID, PEERS_TITLE, "beyond", []))

    # ------------------------------------------------------------------ helpers
    def add(self, case: Case) -> str:
        """Add a case (once per key); returns its key."""
        self.cases.setdefault(case.key, case)
        return case.key

    def section(self, sid: str) -> Section:
        """The section with id ``sid`` (``KeyError`` if none)."""
        for s in self.sections:
            if s.id == sid:
                return s
        raise KeyError(sid)

    @property
    def ids(self) -> list[str]:
        """Every section id, in report order."""
        return [s.id for s in self.sections]

    def open_loop_doc(self, airspeed: float, nonlinear: bool) -> dict[str, Any]:
        """Scenario document of the open-loop regulator run (5 deg initial pitch, 10 s, no controller)."""
        return {"name": f"open_loop_{airspeed:g}_{'nonlinear' if nonlinear else 'linear'}",
                "plant": {"airspeed": airspeed, "nonlinear": nonlinear, "dt": 0.01, "flap_limit_deg": FLAP_LIMIT_DEG,
                          "flap_rate_limit_deg_s": None},
                "initial_state": {"pitch_deg": 5.0}, "duration": 10.0, "reference": [{"t": 0.0, "pitch_deg": 0.0}],
                "controllers": {}, "active": None}

    def open_loop_case(self, airspeed: float, nonlinear: bool) -> str:
        """Add the open-loop case of a plant (once); returns its key."""
        doc = self.open_loop_doc(airspeed, nonlinear)
        return self.add(Case(f"open_loop:{airspeed:g}:{'nonlinear' if nonlinear else 'linear'}", "doc", doc=doc,
                             cost=0.05))

    def _open_loop_row(self, label: str, airspeed: float, nonlinear: bool, thesis_rmse: float, note: str) -> Row:
        """A row with the open-loop response of a plant (reproduces at 12.5 m/s; the 6 m/s gap is known)."""
        return Row(label, describe_open_loop(airspeed, nonlinear), thesis_rmse, None,
                   self.open_loop_case(airspeed, nonlinear), note=note, reproduces_expected=airspeed != 6.0)

    # ------------------------------------------------------------------ chapters 2 and 3
    def _open_loop_section(self) -> None:
        rows = []
        for airspeed in (6.0, 12.5):
            for nonlinear in (False, True):
                value, where = thesis.OPEN_LOOP_THESIS[(airspeed, nonlinear)]
                gap = thesis.OPEN_LOOP_6_NOTE + "; " if airspeed == 6.0 else ""
                rows.append(self._open_loop_row(
                    f"{short_number(airspeed)} m/s, {'nonlinear' if nonlinear else 'linear'}", airspeed, nonlinear,
                    value, note=f"{gap}thesis value from {where}"))
        self.sections.append(Section(
            "open-loop", "Open-loop responses (reference values of the plant)", "2", rows,
            note="At 12.5 m/s the nonlinear plant settles into a limit cycle of about 2 Hz; the linear plant "
                 "diverges (doubling time about 8 s). The plant and its reference values: "
                 "[plant.md](../plant.md).",
            figure="fig_open_loop.png", figure_title="Open-loop responses, 5 deg initial pitch",
            figure_rows=[(r.label, r.case) for r in rows], counterpart="Figures 2.3-2.6"))

    def _kernel_section(self) -> None:
        self.sections.append(Section(
            "kernels", "Identified Volterra kernels", "3", [],
            note="The shipped kernel sets in `config/kernels/` (identified on the nonlinear plant, see "
                 "`aeroelastic identify`); the thesis's Figure 3.1 shows first- and second-order kernels at 6 m/s "
                 "(Prazenica, 2014). V0 responses are each normalised; V1 in 1/s (pitch) and m/(rad s) (plunge).",
            figure="fig_kernels_u6_order2.png", counterpart="Figure 3.1",
            extra_figures=[("fig_kernels_u12p5_order2.png",
                            "the second-order kernels we identified at 12.5 m/s (the thesis has none there), "
                            "4 s window, no fading memory")]))

    # ------------------------------------------------------------------ chapters 4 and 5
    def _lqr_sections(self) -> dict[str, Section]:
        """The LQR result tables (4.9-4.16, 5.5-5.8), by table."""
        return {table: self._lqr_section(table, rows) for table, rows in THESIS_TABLES.items()}

    def _lqr_section(self, table: str, thesis_rows: Sequence[ThesisRow]) -> Section:
        rows = []
        for r in thesis_rows:
            key = self.add(Case(f"lqr:{table}:{r.row}", "lqr_row", ref=f"{table}:{r.row}", controller="LQR",
                                cost=0.1))
            config = (f"{describe_plant(r.airspeed, r.nonlinear)}; {describe_lqr(r.controller_options())} "
                      f"(configuration Table {r.config_table}); {describe_run(False, 10.0)}")
            rows.append(Row(f"row {r.row}", config, r.thesis_rmse_deg, r.thesis_ce_deg, key,
                            note="LQR metric (table note)", reproduces_expected=False))
        caption = thesis.LQR_CAPTIONS[table]
        return Section(table, f"Table {table}: RMSE and control effort, {caption}",
                       "4" if table.startswith("4") else "5", rows, note=thesis.LQR_NOTE,
                       figure=table_figure(table), figure_title=f"Table {table}: {caption}",
                       figure_rows=[(r.label, r.case) for r in rows],
                       counterpart=f"Figures {thesis.LQR_FIGURES[table]}")

    def _mpc_sections(self) -> dict[str, Section]:
        """The MPC result tables (4.17-4.22 and 5.9-5.23 without the comparisons), by table."""
        return {table: self._mpc_section(table, caption, figures)
                for table, (caption, figures) in thesis.MPC_CAPTIONS.items()}

    def _mpc_section(self, table: str, caption: str, figures: str) -> Section:
        rows = []
        figure_rows = []
        if table in thesis.MPC_OPEN_LOOP_ROWS:
            airspeed, nonlinear, value = thesis.MPC_OPEN_LOOP_ROWS[table]
            note = thesis.OPEN_LOOP_6_NOTE if airspeed == 6.0 else ""
            if table == "4.20":
                note = "the open-loop regulator response (5 deg initial pitch, 10 s), as in the thesis's table"
            rows.append(self._open_loop_row("open loop", airspeed, nonlinear, value, note))
            if table != "4.20":  # 4.20 is read as tracking: the regulator's open loop does not belong on its plot
                figure_rows.append(("open loop", rows[-1].case))
        for r in tables.rows([table]):
            rows.append(self._mpc_row(r))
            figure_rows.append((r.label, rows[-1].case))
        return Section(table, f"Table {table}: {caption}", table[0], rows, figure=table_figure(table),
                       figure_title=f"Table {table}: {caption}", figure_rows=figure_rows,
                       counterpart=f"Figures {figures}", exact_column=True)

    def _mpc_row(self, r: tables.TableRow) -> Row:
        """A thesis MPC row: ours with the shipped kernels, and the exact-model column."""
        controller = f"Volterra MPC, order {r.order}"
        files = self.add(Case(f"mpc:{r.key}:files", "mpc_row", ref=f"{r.key}|files", controller=controller,
                              cost=mpc_cost(r)))
        exact = self.add(Case(f"mpc:{r.key}:exact", "mpc_row", ref=f"{r.key}|exact", controller=controller,
                              cost=mpc_cost(r)))
        config = (f"{describe_plant(r.airspeed, r.nonlinear)}; {describe_mpc(dict(r.options(r.kernel_file())))}; "
                  f"{describe_run(r.case == tables.TRACKING, r.run_duration)}")
        return Row(r.label, config, r.thesis_rmse, r.thesis_ce, files, exact_case=exact, note=r.note,
                   reproduces_expected=r.reproduces)

    def _comparison_sections(self, lqr: dict[str, Section], mpc: dict[str, Section]) -> dict[str, Section]:
        """The comparison tables (4.18, 4.21, 5.19, 5.22), which quote rows of the others, by table."""
        sources = {"lqr": lqr, "mpc": mpc}
        out = {}
        for table, (caption, figures, (airspeed, nonlinear, open_loop), quoted) in thesis.COMPARISONS.items():
            open_loop_key = self.open_loop_case(airspeed, nonlinear)
            rows = []
            if open_loop is not None:
                rows.append(self._open_loop_row("open loop", airspeed, nonlinear, open_loop,
                                                thesis.OPEN_LOOP_6_NOTE if airspeed == 6.0 else ""))
            rows += [quote_row(sources[kind][source], label, new_label)
                     for source, label, new_label, kind in quoted]
            figure_rows = [("open loop", open_loop_key)] + [(r.label, r.case) for r in rows if r.label != "open loop"]
            note = "Rows quote other tables (named in the row); their configurations and notes are those rows'."
            if table in ("4.18", "4.21"):
                note += (" The thesis's LMPC rows of chapter 4 are over 6 s (4.17) or are the tracking case (4.20), "
                         "the DLQR rows regulators over 10 s: the thesis compared unlike runs, and so does this "
                         "table, as printed.")
            out[table] = Section(table, f"Table {table}: comparison of the {caption}", table[0], rows, note=note,
                                 figure=table_figure(table), figure_title=f"Table {table}: {caption}",
                                 figure_rows=figure_rows, counterpart=f"Figures {figures}")
        return out

    # ------------------------------------------------------------------ beyond the thesis
    def _beyond_section(self) -> None:
        self._best_design_cases()
        self._kernel_order_cases()
        self.sections.append(Section("beyond", "Beyond the thesis", "beyond", []))

    def _best_design_cases(self) -> None:
        """Our best MPC and best LQR per case: the best trials of the shipped ``aeroelastic tune`` studies
        (:func:`tuned_studies`), their ``best.yaml`` run as they are (the MPC spaces fix the 1 s solve budget). A
        missing or stale study is remembered, and raised by :meth:`cases_for` when "Beyond the thesis" is run."""
        try:
            self.tuned = tuned_studies()
        except ConfigError as exc:  # a missing record: no case to add
            self._tuned_error = exc
            return
        for name, (mpc, lqr) in self.tuned.items():
            if self._tuned_error is None and (mpc.stale or lqr.stale):
                self._tuned_error = ConfigError(mpc.stale or lqr.stale)
            doc = mpc.document()
            self.best_docs[name] = doc
            order = int(doc["controllers"]["mpc"].get("order", 1))
            self.add(Case(f"best:{name}", "doc", doc=doc, controller=f"Volterra MPC, order {order}",
                          cost=1.5 if name == "u12p5_regulator" else 0.8))
            self.add(Case(f"best_lqr:{name}", "doc", doc=lqr.document(), controller="LQR", cost=0.1))

    def _kernel_order_cases(self) -> None:
        """Order 1 vs order 2 kernels at 12.5 m/s, the same MPC designs otherwise."""
        for name in thesis.ORDER_DESIGNS:
            base = load_document(os.path.join(package_root(), "config", "scenarios", f"{name}.yaml"))
            for order in (1, 2):
                doc = {**base, "controllers": {"mpc": dict(base["controllers"]["mpc"])}}
                doc["controllers"]["mpc"].update(kernels=f"config/kernels/u12p5_order{order}.npz", order=order,
                                                 time_limit=MPC_TIME_LIMIT_S)
                key = f"order:{name}:o{order}"
                self.order_docs[key] = doc
                cost = 16.0 if (order == 2 and name == "u12p5_regulator_best") else (1.0 if order == 2 else 0.3)
                self.add(Case(key, "doc", doc=doc, controller=f"Volterra MPC, order {order}", cost=cost))

    # ------------------------------------------------------------------ selection
    def select(self, only: Sequence[str] | None) -> list[Section]:
        """The sections named in ``only`` (all when None or empty), in report order."""
        if not only:
            return list(self.sections)
        unknown = [t for t in only if t not in self.ids]
        if unknown:
            raise ConfigError(f"--only: unknown table {', '.join(repr(u) for u in unknown)} "
                              f"(known: {', '.join(self.ids)})")
        wanted = set(only)
        return [s for s in self.sections if s.id in wanted]

    def _beyond_case_keys(self) -> list[str]:
        """The cases of "Beyond the thesis": ours, and the thesis's final designs and chosen DLQRs beside them."""
        if self._tuned_error is not None:
            raise self._tuned_error
        keys = [k for k in self.cases if k.startswith(("best:", "best_lqr:", "order:"))]
        keys += [key for key, _ in thesis.THESIS_FINAL.values()]
        keys += [k for k in self.cases if k.startswith(thesis.THESIS_CHOSEN_DLQR_PREFIXES)]
        return keys

    def cases_for(self, sections: Sequence[Section]) -> list[Case]:
        """Every case the given sections need (rows, exact-model columns, figures), each once, in order."""
        keys: list[str] = []
        for s in sections:
            if s.id == "beyond":
                keys += self._beyond_case_keys()
            for r in s.rows:
                keys.append(r.case)
                if r.exact_case:
                    keys.append(r.exact_case)
            keys += [k for _, k in s.figure_rows]
        seen: dict[str, None] = {}
        for k in keys:
            seen.setdefault(k, None)
        return [self.cases[k] for k in seen]
