"""The LQR with the actuator in its design: the applied flap fed back, the flap's change per step the input.

Option ``anti_windup: actuator_state`` of an ``lqr`` controller (docs/actuator.md). Today's LQR commands
``beta = -K x`` and the actuator's rate limit cuts that short; the loop then acts with less gain and more
phase lag than it was designed for, and at the flutter speed it diverges (12.5 m/s, 100 deg/s). Here the
servo is part of the design model and the LQR's input is the *change* of the command per step, so the
flap actually applied is a state that the law feeds back:

* the augmented state: the plant's ``x`` (and the LQI integral), the lagged flap ``beta`` (with a lag),
  and the pending commands ``p_1..p_m`` (``m = max(d, 1)``: the commands of the last ``d`` steps not yet
  applied; without a delay ``p_1`` is the servo's reference of the last step, i.e. the flap applied);
* the input ``v``: the new command is ``p_m + v``;
* the chain is the simulator's (:class:`aeroelastic_control.core.actuator.ActuatorDynamics`): the servo's
  reference of the step is ``p_1`` (``p_1 + v`` without a delay), the flap's step average is
  ``c beta + (1 - c) r`` and ``beta' = a beta + (1 - a) r`` (the ZOH model takes the average as the flap
  held over the step: the MPC's approximation too);
* the weights: the plant's Bryson weights as in :func:`lqr_baseline.controller.design_system`, the flap's
  weight (``r_pitch_deg``) on the newest command, and Bryson's rule on ``v`` with :data:`RATE_MARGIN` times
  the largest change the rate limit allows in one step (``rate * dt``; ``r_pitch_deg`` without a rate limit).

The state of the servo comes from the flaps the simulator reports
(:class:`aeroelastic_control.core.actuator.ServoTracker`): after a rate-limited or saturated step the law
continues from the flap really applied, not from its own unmet command, so nothing winds up. The LQI
integral still integrates conditionally (not while the command is limited in the direction it pushes).
Only ``design: discrete``; the gain is designed exactly at every new airspeed (a few ms).
"""

from __future__ import annotations

import math

import numpy as np

from aeroelastic_control.core.actuator import ActuatorDynamics, ServoTracker, limit_flap
from aeroelastic_sim.model import AeroelasticPlant, check_airspeed
from lqr_baseline.design import DEG, LQRDesign, dlqr, zoh
from lqr_baseline.settings import LQRSettings

RATE_MARGIN = 0.5
"""Share of the rate limit's step that Bryson's rule on ``v`` takes as the largest change per step. Measured at
12.5 m/s from 5 deg (config/scenarios/demo_switch.yaml, rate 100 deg/s): 1.0 runs into the limit and ends in
an 11 deg limit cycle; 0.7: 0.681 deg RMSE; 0.5: 0.671; 0.25: 0.721 (docs/actuator.md)."""


def servo_augmented_system(settings: LQRSettings, plant: AeroelasticPlant
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, Q, R)`` of the plant with the servo (see the module docstring), state order
    ``[x (4), z (LQI only), beta (lag only), p_1..p_m]``, SI."""
    dyn = ActuatorDynamics(settings.flap_lag, settings.flap_delay_steps)
    a, c = dyn.lag_factors(settings.dt)
    Ad, Bd = zoh(plant.A, plant.B, settings.dt)
    nz = 1 if settings.integral else 0
    nl = 1 if dyn.lag_s > 0.0 else 0
    m = max(dyn.delay_steps, 1)
    n = 4 + nz + nl + m
    ib, ip = 4 + nz, 4 + nz + nl  # index of beta, of p_1
    # The servo's reference r = Rs xi + Rv v and the flap's step average b = Bs xi + Bv v.
    Rs, Rv = np.zeros(n), 0.0
    Rs[ip] = 1.0
    if dyn.delay_steps == 0:
        Rv = 1.0
    Bs, Bv = (1.0 - c) * Rs, (1.0 - c) * Rv
    if nl:
        Bs[ib] += c
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    A[:4, :4] = Ad
    A[:4] += np.outer(Bd[:, 0], Bs)
    B[:4, 0] = Bd[:, 0] * Bv
    if nz:
        A[4, 4] = 1.0
        A[4, 1] = settings.dt  # z' = z + dt (alpha - ref)
    if nl:
        A[ib] = (1.0 - a) * Rs
        A[ib, ib] += a
        B[ib, 0] = (1.0 - a) * Rv
    for j in range(m - 1):  # the delay line moves on
        A[ip + j, ip + j + 1] = 1.0
    A[ip + m - 1, ip + m - 1] = 1.0  # the newest command: p_m + v
    B[ip + m - 1, 0] = 1.0
    q, r = settings.weights()
    Q = np.zeros((n, n))
    Q[:4, :4] = q
    if nz:
        Q[4, 4] = settings.integral_gain * DEG ** 2
    Q[ip + m - 1, ip + m - 1] = float(np.asarray(r).reshape(-1)[0])
    step = settings.flap_rate_limit * settings.dt if settings.flap_rate_limit is not None \
        else math.radians(settings.r_pitch_deg)
    return A, B, Q, np.array([[1.0 / (RATE_MARGIN * step) ** 2]])


def servo_design(settings: LQRSettings, plant: AeroelasticPlant) -> LQRDesign:
    """The discrete LQR of :func:`servo_augmented_system`."""
    A, B, Q, R = servo_augmented_system(settings, plant)
    return dlqr(A, B, Q, R, dt=settings.dt)


class ServoStateLQR:
    """The law of the module docstring; used by :class:`lqr_baseline.controller.LQRController` with
    ``anti_windup: actuator_state`` (it owns the servo tracking and the gain).

    Parameters
    ----------
    settings:
        The LQR settings (``design: discrete``).
    plant:
        Design plant at the current airspeed.
    """

    def __init__(self, settings: LQRSettings, plant: AeroelasticPlant) -> None:
        self.settings = settings
        self.dynamics = ActuatorDynamics(settings.flap_lag, settings.flap_delay_steps)
        self.servo = ServoTracker(self.dynamics, settings.dt)
        self.design = servo_design(settings, plant)
        self.gain = self.design.K[0].copy()
        self.z = 0.0

    def redesign(self, plant: AeroelasticPlant) -> None:
        """The gain at ``plant``'s airspeed (exact design; the servo state and the integral are kept)."""
        check_airspeed(plant.airspeed)
        self.design = servo_design(self.settings, plant)
        self.gain = self.design.K[0].copy()

    def reset(self) -> None:
        self.servo.reset()
        self.z = 0.0

    def command(self, dx: np.ndarray, reference: float, pitch: float, beta_ss: float) -> tuple[float, bool]:
        """The limited command (rad) for the state's deviation ``dx`` from the reference's steady state (SI),
        and whether the actuator's limits cut it."""
        s, servo = self.settings, self.servo
        xi = [*dx]
        if s.integral:
            xi.append(self.z)
        if self.dynamics.lag_s > 0.0:
            xi.append(servo.flap - beta_ss)
        pending = list(servo.pending) if servo.pending else [servo.reference]
        xi += [p - beta_ss for p in pending]
        v = -float(self.gain @ np.asarray(xi))
        anchor = servo.anchor
        wanted = anchor + v
        beta = limit_flap(wanted, anchor, s.flap_limit, s.flap_rate_limit, s.dt)
        limited = beta != wanted
        if s.integral:
            dz = s.dt * (pitch - reference)
            k_i = self.gain[4]
            push = -k_i * dz
            if not (limited and ((wanted > beta and push > 0.0) or (wanted < beta and push < 0.0))):
                self.z += dz
        servo.commanded(beta)
        return beta, limited
