"""PID control per channel, with the inversion and feed-forward of (2.6).

Per channel ``[z, phi, theta, psi]``, ``e = X_d - X`` and its rate ``e' = X_d' - X'``
(the derivative acts on the error rate, measured, not differenced), and the
integral ``I`` (the controller's state, one per channel, zero at the start)::

    I <- clip(I + e dt, -I_max, I_max),     I_max = integral_limit / ki    (anti-windup)
    v  = kp e + ki I + kd e' + X_d''

then the inversion of :mod:`~quadswarm_cli.controllers.inversion` (gravity and tilt
in U1, gyroscopic and coupling terms in U2-U4), exactly as (2.6) does after its
reaching law. The clamp bounds the integral's contribution, ``|ki I| <=
integral_limit`` (m/s^2 for z, rad/s^2 for the angles; ``ki = 0`` leaves ``I``
unbounded, and unused). ``dt`` is the control period.

After the inversion each channel of the nominal plant is ``e''' + kd e'' + kp e'
+ ki e = 0`` (the polynomial ``s^3 + kd s^2 + kp s + ki``, stable iff ``kd kp >
ki``), which is what the default bounds are chosen for (docs/model.md section 2).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from quadswarm_cli.config.common import ChannelWeights, Strict
from quadswarm_cli.controllers.base import Controller
from quadswarm_cli.controllers.inversion import invert

CHANNELS = ("z", "phi", "theta", "psi")
NAMES = tuple(f"{g}_{c}" for c in CHANNELS for g in ("kp", "ki", "kd"))
UNITS = tuple(u for c in CHANNELS for u in ("1/s^2", "1/s^3", "1/s"))
# search box per channel (kp, ki, kd): every triple closed-loop pole between
# 0.05 and 10 rad/s, the range of the SMC's sliding-surface slopes c (docs/model.md)
LOWER = (0.005, 0.0, 0.05) * 4
UPPER = (300.0, 1000.0, 30.0) * 4
# a triple pole at -4 rad/s in every channel: kp = 3 p^2, ki = p^3, kd = 3 p
DEFAULTS = (48.0, 64.0, 12.0) * 4


def pid_inputs(state, ref, gains, Wr, limit, p, dt, integral, U, trig):
    """PID control inputs for the four channels (module docstring).

    ``gains (..., 12)`` in :data:`NAMES` order; ``limit (4,)`` the integral's largest
    contribution per channel (m/s^2, rad/s^2); ``integral (..., 4)`` the integrals of the
    errors (m s, rad s), updated in place; the rest as in
    :func:`~quadswarm_cli.controllers.smc.smc_inputs`.
    """
    for c in range(4):
        iy = 5 if c == 0 else c - 1
        e = ref[..., c, 0] - state[..., iy]
        de = ref[..., c, 1] - state[..., iy + 6]
        kp = gains[..., 3 * c]
        ki = gains[..., 3 * c + 1]
        kd = gains[..., 3 * c + 2]
        i_max = limit[c] / np.maximum(ki, 1e-300)  # ki = 0: unbounded, the term is 0
        integral[..., c] = np.minimum(i_max, np.maximum(-i_max, integral[..., c] + e * dt))
        U[..., c] = kp * e + ki * integral[..., c] + kd * de + ref[..., c, 2]
    invert(state, Wr, p, U, trig)


def control(state, ref, gains, Wr, settings, p, dt, mem, U, trig):
    """The controller contract's function: ``settings`` = the four integral limits,
    ``mem (..., 4)`` the integrals."""
    pid_inputs(state, ref, gains, Wr, settings, p, dt, mem, U, trig)


class PIDSettings(Strict):
    """``controller: {kind: pid}``: anti-windup by clamping the integral."""

    kind: Literal["pid"] = "pid"
    integral_limit: ChannelWeights = Field(
        ChannelWeights(z=5.0, phi=5.0, theta=5.0, psi=5.0),
        description="largest |ki I| per channel: m/s^2 (z), rad/s^2 (angles)")


def settings_of(cfg: PIDSettings) -> np.ndarray:
    """The four integral limits, channel order."""
    return np.array(cfg.integral_limit.as_tuple())


PID = Controller(
    name="pid", param_names=NAMES, units=UNITS, lower=LOWER, upper=UPPER, defaults=DEFAULTS,
    state_size=4, Settings=PIDSettings, settings_of=settings_of, control=control,
    uses={"invert": invert, "pid_inputs": pid_inputs},
    summary="PID per channel, derivative on the error rate, with (2.6)'s inversion")
