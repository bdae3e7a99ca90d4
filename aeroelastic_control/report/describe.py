"""The configuration of a run, in words: plant, case, MPC and LQR options, a whole scenario document.

Every row of the report carries such a line, so that a reader can rerun it
without reading code. Numbers print with ``%g`` (:func:`short_number`).
"""

from __future__ import annotations

from typing import Any

from aeroelastic_control.report.conventions import FLAP_LIMIT_DEG, MPC_TIME_LIMIT_S
from volterra_mpc.offset_free import OffsetFreeSettings
from volterra_mpc.settings import MPCSettings


def short_number(x: float) -> str:
    """``x`` in its shortest form (``%g``): 0.25, 10, 1e-05."""
    return f"{x:g}"


def describe_plant(airspeed: float, nonlinear: bool) -> str:
    """``"U = 6 m/s, nonlinear plant"`` plus the actuator limits."""
    plant = "nonlinear plant (k_α2 = 14.1 N m)" if nonlinear else "linear plant (k_α2 = 0)"
    return (f"U = {short_number(airspeed)} m/s, {plant}, dt 0.01 s, flap limit ±{short_number(FLAP_LIMIT_DEG)} deg, "
            "no rate limit")


def describe_run(tracking: bool, duration: float) -> str:
    """The case and the run length the metrics are taken over."""
    if tracking:
        return f"tracking: from rest, 1 deg pitch reference from t = 0, metrics over {short_number(duration)} s"
    return f"regulator: 5 deg initial pitch, reference 0, metrics over {short_number(duration)} s"


def describe_open_loop(airspeed: float, nonlinear: bool) -> str:
    """The open-loop regulator run (no controller, 10 s) on a plant."""
    return f"{describe_plant(airspeed, nonlinear)}; no controller (flap 0); {describe_run(False, 10.0)}"


def describe_mpc(opts: dict[str, Any]) -> str:
    """Every option of a ``volterra_mpc`` controller, in words."""
    order = int(opts.get("order", 1))
    kernels = opts["kernels"]
    source = "the plant's exact Volterra expansion" if kernels == "exact" else f"identified kernels `{kernels}`"
    model = "linear model V0 + V1" if order == 1 else "V0 + " + " + ".join(f"V{k}" for k in range(1, order + 1))
    pad = opts.get("pad_to")
    integral = opts.get("integral")
    terminal = opts.get("terminal_cost")
    horizons = (f"T_H {short_number(opts['horizon'])} s, T_C {short_number(opts['control_horizon'])} s, "
                f"ΔT_D {short_number(opts['node_spacing'])} s")
    weights = (f"w_α {short_number(opts.get('w_pitch', MPCSettings.w_pitch))}, "
               f"w_β {short_number(opts.get('w_flap', MPCSettings.w_flap))}")
    padding = f"kernels padded to {short_number(pad)} s" if pad else "kernels not padded"
    integral_action = f"integral action {short_number(integral)} /s" if integral else "no integral action"
    offset_free = OffsetFreeSettings.from_option(opts.get("offset_free"), "offset_free")
    if offset_free is not None:
        integral_action += (f", offset-free by a disturbance estimate (time constant "
                            f"{short_number(offset_free.time_constant)} s, window {short_number(offset_free.window)} s)")
    terminal_cost = f"terminal cost ×{short_number(terminal)}" if terminal else "no terminal cost"
    budget = short_number(opts.get("time_limit", MPC_TIME_LIMIT_S))
    return (f"Volterra MPC, order {order} ({model}) from {source}; {horizons}, {weights}, "
            f"first node {opts.get('first_node', MPCSettings.first_node)}, {padding}, {integral_action}, {terminal_cost}, "
            f"solve budget {budget} s")


def describe_lqr(opts: dict[str, Any]) -> str:
    """Every option of an ``lqr`` controller, in words."""
    design = opts.get("design", "discrete")
    kind = {"continuous": "continuous-time LQR (CARE)", "discrete": "discrete-time LQR (DARE, ZOH at 0.01 s)",
            "fixed_horizon": "fixed-horizon LQR"}[design]
    q = opts.get("qmax", {})
    if int(opts.get("q_method", 1)) == 1:
        weights = (f"Q method 1 (Bryson on all states): h_max {short_number(q['plunge'])} m, "
                   f"ḣ_max {short_number(q['plunge_rate'])} m/s, α_max {short_number(q['pitch_deg'])} deg, "
                   f"α̇_max {short_number(q['pitch_rate_deg_s'])} deg/s")
    else:
        weights = f"Q method 2 (pitch only): α_max {short_number(q['pitch_deg'])} deg"
    tracking = opts.get("tracking", "feedforward")
    gain = short_number(float(f"{float(opts.get('integral_gain', 100.0)):.6g}"))
    track = (f"LQI (feed-forward plus pitch-error integral, integral weight {gain} /(deg s)^2)"
             if tracking == "integral" else "steady-state feed-forward, no integral")
    return f"{kind}; {weights}; R_pitch {short_number(opts['r_pitch_deg'])} deg; {track}"


def describe_doc(doc: dict[str, Any]) -> str:
    """Full configuration of a scenario document with one active controller."""
    plant = doc["plant"]
    ctrl = doc["controllers"][doc["active"]]
    text = describe_mpc(ctrl) if ctrl["type"] == "volterra_mpc" else describe_lqr(ctrl)
    tracking = abs(float(doc["reference"][0]["pitch_deg"])) > 0
    return f"{describe_plant(plant['airspeed'], plant['nonlinear'])}; {text}; {describe_run(tracking, doc['duration'])}"
