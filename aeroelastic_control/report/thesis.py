"""The thesis's tables as the report lays them out: captions, figure numbers, quoted rows, final designs, notes.

Data only. The rows themselves (configurations and printed numbers) live
with their controllers: :mod:`lqr_baseline.study` (LQR Tables 4.9-4.16,
5.5-5.8) and :mod:`volterra_mpc.tables` (MPC Tables 4.17-4.22, 5.9-5.23).
This module adds what the report needs around them. Text that goes into
``docs/report/README.md`` links the repository's own documentation with
paths relative to that file (``../metrics.md``).
"""

from __future__ import annotations

#: LQR result tables: caption (what the table's rows are).
LQR_CAPTIONS = {
    "4.9": "continuous-time LQR, Q method 1, linear plant, 6 m/s",
    "4.10": "continuous-time LQR, Q method 2, linear plant, 6 m/s",
    "4.11": "continuous-time LQR, Q method 1, linear plant, 12.5 m/s",
    "4.12": "continuous-time LQR, Q method 2, linear plant, 12.5 m/s",
    "4.13": "discrete-time LQR, Q method 1, linear plant, 6 m/s",
    "4.14": "discrete-time LQR, Q method 2, linear plant, 6 m/s",
    "4.15": "discrete-time LQR, Q method 1, linear plant, 12.5 m/s",
    "4.16": "discrete-time LQR, Q method 2, linear plant, 12.5 m/s",
    "5.5": "discrete-time LQR, Q method 1, nonlinear plant, 6 m/s",
    "5.6": "discrete-time LQR, Q method 2, nonlinear plant, 6 m/s",
    "5.7": "discrete-time LQR, Q method 1, nonlinear plant, 12.5 m/s",
    "5.8": "discrete-time LQR, Q method 2, nonlinear plant, 12.5 m/s",
}

#: LQR result tables: the thesis figures that show their responses.
LQR_FIGURES = {"4.9": "4.1-4.2", "4.10": "4.3-4.4", "4.11": "4.5-4.6", "4.12": "4.7-4.8", "4.13": "4.9-4.10",
               "4.14": "4.11-4.12", "4.15": "4.13-4.14", "4.16": "4.15-4.16", "5.5": "5.1-5.2", "5.6": "5.3-5.4",
               "5.7": "5.5-5.6", "5.8": "5.7-5.8"}

#: MPC result tables: (caption, the thesis figures that show their responses).
MPC_CAPTIONS = {
    "4.17": ("LMPC regulator, linear plant, 6 m/s", "4.22-4.23"),
    "4.19": ("LMPC tracking, linear plant, 6 m/s", "4.26-4.27"),
    "4.20": ("LMPC 'regulator' (numbers of the tracking case), linear plant, 12.5 m/s", "4.28-4.29"),
    "4.22": ("LMPC tracking, titled 12.5 m/s (numbers of 6 m/s tracking), linear plant", "4.32-4.33"),
    "5.9": ("linear MPC regulator, nonlinear plant, 6 m/s, T_H 4 s, T_C 2 s", "5.9-5.10"),
    "5.10": ("linear MPC tracking, nonlinear plant, 6 m/s, T_H 4 s, T_C 2 s", "5.11-5.12"),
    "5.11": ("second- and third-order NMPC regulator, 6 m/s, T_H 2 s, T_C 2 s", "5.13-5.16"),
    "5.12": ("second- and third-order NMPC tracking, 6 m/s, T_H 2 s, T_C 2 s", "5.17-5.20"),
    "5.13": ("NMPC regulator with varying control horizon, 6 m/s", "5.25-5.26"),
    "5.14": ("NMPC tracking with varying control horizon, 6 m/s", "5.27-5.28"),
    "5.15": ("NMPC regulator and tracking with padded and non-padded kernels, 6 m/s", "5.29-5.32"),
    "5.16": ("NMPC regulator with pitch and control weights, 6 m/s", "5.33-5.34"),
    "5.17": ("NMPC tracking with pitch and control weights, 6 m/s", "5.35-5.36"),
    "5.18": ("NMPC final designs, regulator and tracking, 6 m/s", "5.37-5.40"),
    "5.20": ("linear MPC regulator, nonlinear plant, 12.5 m/s", "5.43-5.44"),
    "5.21": ("linear MPC regulator with weights, nonlinear plant, 12.5 m/s", "5.45-5.46"),
    "5.23": ("linear MPC tracking, nonlinear plant, 12.5 m/s", "5.49-5.50"),
}

#: MPC tables whose rows include the open-loop response: (airspeed m/s, nonlinear, thesis pitch RMSE deg).
MPC_OPEN_LOOP_ROWS = {"4.17": (6.0, False, 0.606), "4.20": (12.5, False, 4.421), "5.9": (6.0, True, 0.588),
                      "5.20": (12.5, True, 3.272)}

#: The thesis's open-loop pitch RMSE (5 deg initial pitch, 10 s) per (airspeed, nonlinear), and the table it is in.
OPEN_LOOP_THESIS = {(12.5, False): (4.421, "Table 4.20"), (12.5, True): (3.272, "Table 5.20"),
                    (6.0, False): (0.606, "Table 4.17"), (6.0, True): (0.588, "Table 5.9")}

#: Comparison tables: (caption, thesis figures, (airspeed, nonlinear, thesis open-loop RMSE or None),
#: quoted rows as (source table, source row label, label here, "mpc" or "lqr")).
COMPARISONS = {
    "4.18": ("controllers chosen at 6 m/s, linear plant", "4.24-4.25", (6.0, False, None),
             [("4.17", "dTD0.25", "LMPC", "mpc"), ("4.13", "row 1", "DLQR (Q method 1)", "lqr"),
              ("4.14", "row 4", "DLQR (Q method 2)", "lqr")]),
    "4.21": ("controllers chosen at 12.5 m/s, linear plant", "4.30-4.31", (12.5, False, None),
             [("4.20", "dTD0.25", "LMPC", "mpc"), ("4.15", "row 3", "DLQR (Q method 1)", "lqr"),
              ("4.16", "row 2", "DLQR (Q method 2)", "lqr")]),
    "5.19": ("controllers chosen at 6 m/s, nonlinear plant", "5.41-5.42", (6.0, True, 0.588),
             [("5.18", "regulator", "NMPC", "mpc"), ("5.5", "row 3", "DLQR (Q method 1)", "lqr"),
              ("5.6", "row 5", "DLQR (Q method 2)", "lqr")]),
    "5.22": ("controllers chosen at 12.5 m/s, nonlinear plant", "5.47-5.48", (12.5, True, 3.272),
             [("5.21", "w90_10", "LMPC", "mpc"), ("5.7", "row 3", "DLQR (Q method 1)", "lqr"),
              ("5.8", "row 4", "DLQR (Q method 2)", "lqr")]),
}

#: Every result table of chapters 4 and 5, in report order.
TABLE_ORDER = ["4.9", "4.10", "4.11", "4.12", "4.13", "4.14", "4.15", "4.16", "4.17", "4.18", "4.19", "4.20",
               "4.21", "4.22", "5.5", "5.6", "5.7", "5.8", "5.9", "5.10", "5.11", "5.12", "5.13", "5.14", "5.15",
               "5.16", "5.17", "5.18", "5.19", "5.20", "5.21", "5.22", "5.23"]

#: The tables of the headline (the final designs).
HEADLINE_TABLES = ("5.18", "5.19", "5.20", "5.21", "5.22")

#: The four cases of "Beyond the thesis" (also the names of config/scenarios/<name>_best.yaml), and their titles.
CASE_TITLES = {"u6_regulator": "6 m/s regulator", "u6_tracking": "6 m/s tracking",
               "u12p5_regulator": "12.5 m/s regulator", "u12p5_tracking": "12.5 m/s tracking"}

#: Per case: the case key of the thesis's final design there (our run of it) and its label.
THESIS_FINAL = {
    "u6_regulator": ("mpc:5.18:regulator:files", "Table 5.18 regulator"),
    "u6_tracking": ("mpc:5.18:tracking:files", "Table 5.18 tracking"),
    "u12p5_regulator": ("mpc:5.21:w90_10:files", "Table 5.21 w 90/10 (5.22's LMPC)"),
    "u12p5_tracking": ("mpc:5.23:dTD0.1:files", "Table 5.23 dT_D 0.1"),
}

#: Per case: the thesis's printed pitch RMSE and control effort of its final design, deg.
THESIS_FINAL_VALUES = {"u6_regulator": (0.552, 1.025), "u6_tracking": (0.235, 6.622),
                       "u12p5_regulator": (0.407, 1.429), "u12p5_tracking": (0.170, 2.322)}

#: Per regulator case: the case key of the DLQR the thesis chose (our run of it) and its printed pitch RMSE, deg.
THESIS_CHOSEN_DLQR = {"u6_regulator": ("lqr:5.5:3", 1.722), "u12p5_regulator": ("lqr:5.7:3", 1.836)}

#: Case-key prefixes of the thesis's chosen DLQRs of Tables 5.19 and 5.22 (compared in "Beyond the thesis").
THESIS_CHOSEN_DLQR_PREFIXES = ("lqr:5.5:3", "lqr:5.6:5", "lqr:5.7:3", "lqr:5.8:4")

#: The 12.5 m/s MPC designs run with order 1 and order 2 kernels (config/scenarios/<name>.yaml), and their titles.
ORDER_DESIGNS = {"u12p5_regulator_best": "our best regulator", "u12p5_tracking_best": "our best tracking",
                 "u12p5_regulator_thesis": "thesis regulator (5.21 w 90/10)",
                 "u12p5_tracking_thesis": "thesis tracking (5.23 dT_D 0.1)"}

#: Note of every LQR table.
LQR_NOTE = ("The thesis's LQR tables do not reproduce under its own stated metric (10 s, every 0.01 s sample, "
            "5 deg initial pitch) with any reading of the units (see [reproduction.md](../reproduction.md)): designs "
            "that barely move the flap (CE 0.07-0.26) are printed with pitch RMSE 1.63-1.64, while the open-loop "
            "RMSE over 10 s is 0.61-0.63, so those numbers were not computed over the whole 10 s run (they match an "
            "RMSE over roughly the first 1.5 s, loosely), and several rows contradict each other (RMS effort above "
            "the stated peak deflection, effort not monotone in the weights). Ours use the metric of "
            "[metrics.md](../metrics.md); nothing is fitted to the thesis's numbers. Q and R follow Bryson's rule "
            "in degrees (Q = diag(1/Qmax^2), R = 1/R_pitch^2), the reading most consistent with the trends.")

#: Note of the 6 m/s open-loop rows.
OPEN_LOOP_6_NOTE = ("[plant.md](../plant.md): at 6 m/s the thesis's open-loop RMSE is about 3 % below ours on both "
                    "plants; nothing in the thesis explains it (the 12.5 m/s values match), and the model is not "
                    "tuned to it")
