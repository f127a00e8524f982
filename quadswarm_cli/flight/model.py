"""The vehicle, written once for both engines (its controllers: :mod:`quadswarm_cli.controllers`).

Every function here is *pointwise over leading axes*: it indexes only the last
axis (``state[..., 6]``), so the same source runs

* as plain numpy on batches, ``state (B, 12)`` (the reference engine), and
* compiled by numba on one vehicle, ``state (12,)`` (the fast kernel, see
  :mod:`quadswarm_cli.flight.simulate`, which jit-compiles these functions).

Outputs are written into caller-owned buffers so that the compiled time loop
allocates nothing. Equation numbers are the thesis's; see docs/model.md.
"""

from __future__ import annotations

import numpy as np

#: A state component whose magnitude reaches this has diverged (m, m/s, rad/s).
DIVERGENCE_LIMIT = 1.0e6
#: |phi| or |theta| at or past this is a flipped vehicle: (2.6)'s U1 is singular there.
ATTITUDE_LIMIT = 0.5 * np.pi - 1.0e-6


def position_loop(ux, uy, uz, psi, phi, theta, p):
    """Position outer loop (2.7)/(2.8): virtual accelerations to attitude and thrust.

    Returns ``(phi_d, theta_d, U1)``; with this ``U1``, (2.1) gives ``z'' = u_z``.
    ``phi``/``theta`` are the current attitude (U1 compensates the actual tilt).
    """
    theta_d = np.arctan((ux * np.cos(psi) + uy * np.sin(psi)) / (uz + p.g))  # (2.7)
    phi_d = np.arctan(np.cos(theta_d) * (ux * np.sin(psi) - uy * np.cos(psi)) / (uz + p.g))
    U1 = p.m * (uz + p.g) / (np.cos(phi) * np.cos(theta))  # (2.8)
    return phi_d, theta_d, U1


def rotor_command(U, p):
    """Squared rotor speeds ``(Om1^2, .., Om4^2)`` that realise ``U (..., 4)``: (2.3)
    ``Om^2 = A^-1 U`` in closed form, each clipped at 0 (a rotor cannot spin at an
    imaginary speed) and, when the vehicle has a speed limit, at ``p.om2_max``."""
    f1 = U[..., 0] / p.Kf
    f2 = U[..., 1] / p.Kf
    f3 = U[..., 2] / p.Kf
    f4 = U[..., 3] / p.Km
    w1 = np.maximum(0.0, 0.25 * (f1 + f4) + 0.5 * f3)
    w2 = np.maximum(0.0, 0.25 * (f1 - f4) - 0.5 * f2)
    w3 = np.maximum(0.0, 0.25 * (f1 + f4) - 0.5 * f3)
    w4 = np.maximum(0.0, 0.25 * (f1 - f4) + 0.5 * f2)
    if p.om2_max < np.inf:
        w1 = np.minimum(p.om2_max, w1)
        w2 = np.minimum(p.om2_max, w2)
        w3 = np.minimum(p.om2_max, w3)
        w4 = np.minimum(p.om2_max, w4)
    return w1, w2, w3, w4


def rotor_inputs(w1, w2, w3, w4, Kf, Km, Ua):
    """The inputs ``Ua (..., 4)`` rotors at squared speeds ``w1 .. w4`` apply: (2.3) ``A Om^2``."""
    Ua[..., 0] = Kf * (w1 + w2 + w3 + w4)
    Ua[..., 1] = Kf * (w4 - w2)
    Ua[..., 2] = Kf * (w1 - w3)
    Ua[..., 3] = Km * (w1 - w2 + w3 - w4)


def rotor_map(U, p, Ua):
    """Rotor speeds from commanded inputs, and the inputs the rotors really apply.

    Solves (2.3) with :func:`rotor_command` and returns the residual rotor speed
    ``Wr = -Om1 + Om2 - Om3 + Om4`` (2.4), rad/s.

    Actuator saturation is real only when the vehicle has a rotor speed limit
    (``p.om2_max`` finite): then the applied inputs are ``Ua = A Om^2`` of the
    clipped speeds. Without a limit (the default, and the thesis's idealisation)
    the actuators deliver the commanded inputs, ``Ua = U``.
    """
    w1, w2, w3, w4 = rotor_command(U, p)
    if p.om2_max < np.inf:
        rotor_inputs(w1, w2, w3, w4, p.Kf, p.Km, Ua)
    else:
        for i in range(4):
            Ua[..., i] = U[..., i]
    return -np.sqrt(w1) + np.sqrt(w2) - np.sqrt(w3) + np.sqrt(w4)


def rotor_lag(U, p, om, decay, Kf, Km, Ua):
    """First-order rotor-speed lag over one step (docs/model.md, actuators).

    The rotor speeds ``om (..., 4)`` (rad/s, states, updated in place) move toward
    the speeds that realise the command ``U`` (:func:`rotor_command` with the
    controller's ``p``) by the exact solution of ``tau Om' = Om_c - Om`` over the
    step, ``decay = exp(-dt / tau)``; the plant's rotors (factors ``Kf``, ``Km``)
    then apply ``Ua = A Om^2`` of the new speeds over the step. Returns the residual
    rotor speed (2.4) of the new speeds.
    """
    w1, w2, w3, w4 = rotor_command(U, p)
    om[..., 0] = np.sqrt(w1) + (om[..., 0] - np.sqrt(w1)) * decay
    om[..., 1] = np.sqrt(w2) + (om[..., 1] - np.sqrt(w2)) * decay
    om[..., 2] = np.sqrt(w3) + (om[..., 2] - np.sqrt(w3)) * decay
    om[..., 3] = np.sqrt(w4) + (om[..., 3] - np.sqrt(w4)) * decay
    o1, o2, o3, o4 = om[..., 0], om[..., 1], om[..., 2], om[..., 3]
    rotor_inputs(o1 * o1, o2 * o2, o3 * o3, o4 * o4, Kf, Km, Ua)
    return -o1 + o2 - o3 + o4


# Counter-based normal deviates (splitmix64 finaliser, then Box-Muller): the deviate
# of (key, counter) does not depend on the batch it is drawn in, in either engine.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_ONE = np.uint64(1)
_TWO_M53 = 2.0 ** -53


def _mix(x):
    x = x + _GOLDEN
    x = (x ^ (x >> _S30)) * _MIX1
    x = (x ^ (x >> _S27)) * _MIX2
    return x ^ (x >> _S31)


def gaussian(key, counter):
    """A standard normal deviate from ``key`` and ``counter`` (uint64, same shape)."""
    h1 = _mix(key ^ _mix(counter))
    h2 = _mix(h1)
    u1 = ((h1 >> _S11) + _ONE) * _TWO_M53  # (0, 1]
    u2 = (h2 >> _S11) * _TWO_M53
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


#: state components the controller measures with noise, and which of the four noise
#: standard deviations ``[attitude, rate, altitude, climb rate]`` each gets
MEASURED = (0, 1, 2, 6, 7, 8, 5, 11)
MEASURED_STD = (0, 0, 0, 1, 1, 1, 2, 3)
#: counters per step: 0-7 the measurement noise, 8-10 the turbulence
COUNTERS_PER_STEP = 16


def measure(state, key, k, std, out):
    """What the controller sees at step ``k``: ``state`` with zero-mean Gaussian noise
    of standard deviations ``std (4,)`` on :data:`MEASURED`; written to ``out``."""
    for i in range(12):
        out[..., i] = state[..., i]
    for j in range(8):
        sigma = std[MEASURED_STD[j]]
        if sigma > 0.0:
            counter = key * np.uint64(0) + np.uint64(k * COUNTERS_PER_STEP + j)
            out[..., MEASURED[j]] = state[..., MEASURED[j]] + sigma * gaussian(key, counter)


def wind(t, k, key, w, turb, dt):
    """Wind velocity ``(wx, wy, wz)`` (m/s) at step ``k`` (time ``t``) of one member.

    ``w (..., 10)``: constant wind (3), 1-cos gust amplitude (3), gust start and
    duration (s), turbulence standard deviation (m/s) and time constant (s).
    ``turb (..., 3)``: the turbulence velocity, a first-order Gauss-Markov process
    (the Dryden spectrum's first-order form) advanced here by its exact discrete
    form; at ``k = 0`` it is drawn from its stationary distribution.
    """
    phase = np.minimum(1.0, np.maximum(0.0, (t - w[..., 6]) / w[..., 7]))
    bump = 0.5 * (1.0 - np.cos(2.0 * np.pi * phase))  # 0 outside the gust
    sigma = w[..., 8]
    a = np.exp(-dt / w[..., 9])
    if k == 0:
        keep = 0.0 * a
        gain = sigma
    else:
        keep = a
        gain = sigma * np.sqrt(1.0 - a * a)
    for i in range(3):
        counter = key * np.uint64(0) + np.uint64(k * COUNTERS_PER_STEP + 8 + i)
        turb[..., i] = keep * turb[..., i] + gain * gaussian(key, counter)
    return (w[..., 0] + w[..., 3] * bump + turb[..., 0],
            w[..., 1] + w[..., 4] * bump + turb[..., 1],
            w[..., 2] + w[..., 5] * bump + turb[..., 2])


def angle_trig(state):
    """``(sin phi, cos phi, sin theta, cos theta, sin psi, cos psi)`` of ``state``."""
    phi = state[..., 0]
    theta = state[..., 1]
    psi = state[..., 2]
    return np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), np.sin(psi), np.cos(psi)


def stage_trig(trig, state, h, k):
    """:func:`angle_trig` of an RK stage ``state = base + h k``, given ``trig`` of the base.

    Here (the reference) the plain formula, evaluated afresh; the compiled kernel
    swaps in angle addition from ``trig`` (:mod:`quadswarm_cli.flight.simulate`).
    """
    return angle_trig(state)


def derivative(state, Ua, Wr, p, out, trig=None, drag=None):
    """State derivative of the vehicle (2.1) under applied inputs ``Ua`` (..., 4);
    ``trig`` is :func:`angle_trig` of ``state`` (computed if not given).

    ``drag = (c_d / m, wx, wy, wz)``: the wind force ``c_d (w - v)`` (linear drag on
    the air-relative velocity, N) divided by the mass, added to the translational
    accelerations; ``None`` (no wind) leaves (2.1) as it is."""
    if trig is None:
        trig = angle_trig(state)
    dphi = state[..., 6]
    dtheta = state[..., 7]
    dpsi = state[..., 8]
    for i in range(6):
        out[..., i] = state[..., i + 6]
    sphi, cphi, sth, cth, spsi, cpsi = trig
    thrust = Ua[..., 0] / p.m
    out[..., 6] = p.b1 * Ua[..., 1] + p.a1 * dtheta * dpsi - p.a2 * dtheta * Wr  # (2.1)
    out[..., 7] = p.b2 * Ua[..., 2] + p.a3 * dphi * dpsi + p.a4 * dphi * Wr
    out[..., 8] = p.b3 * Ua[..., 3] + p.a5 * dphi * dtheta
    out[..., 9] = thrust * (sphi * spsi + cphi * cpsi * sth)
    out[..., 10] = thrust * (cphi * spsi * sth - cpsi * sphi)
    out[..., 11] = thrust * cphi * cth - p.g
    if drag is not None:
        out[..., 9] += drag[0] * (drag[1] - state[..., 9])
        out[..., 10] += drag[0] * (drag[2] - state[..., 10])
        out[..., 11] += drag[0] * (drag[3] - state[..., 11])


def rk4_step(state, Ua, Wr, p, dt, k1, k2, k3, k4, tmp, trig=None, drag=None):
    """One classical Runge-Kutta step in place, inputs (and the wind of ``drag``) held
    (zero-order hold); ``trig``: :func:`angle_trig` of ``state`` if already known."""
    if trig is None:
        trig = angle_trig(state)
    derivative(state, Ua, Wr, p, k1, trig, drag)
    for i in range(12):
        tmp[..., i] = state[..., i] + 0.5 * dt * k1[..., i]
    derivative(tmp, Ua, Wr, p, k2, stage_trig(trig, tmp, 0.5 * dt, k1), drag)
    for i in range(12):
        tmp[..., i] = state[..., i] + 0.5 * dt * k2[..., i]
    derivative(tmp, Ua, Wr, p, k3, stage_trig(trig, tmp, 0.5 * dt, k2), drag)
    for i in range(12):
        tmp[..., i] = state[..., i] + dt * k3[..., i]
    derivative(tmp, Ua, Wr, p, k4, stage_trig(trig, tmp, dt, k3), drag)
    for i in range(12):
        state[..., i] = state[..., i] + dt / 6.0 * (
            k1[..., i] + 2.0 * k2[..., i] + 2.0 * k3[..., i] + k4[..., i]
        )


def euler_step(state, Ua, Wr, p, dt, k1, trig=None, drag=None):
    """One explicit Euler step in place, inputs held; ``trig`` as in :func:`rk4_step`."""
    if trig is None:
        trig = angle_trig(state)
    derivative(state, Ua, Wr, p, k1, trig, drag)
    for i in range(12):
        state[..., i] = state[..., i] + dt * k1[..., i]


def diverged(state):
    """True where a state has left the region where the model and (2.6) are valid.

    Non-finite values, any component with magnitude >= ``DIVERGENCE_LIMIT``, or
    ``|phi|``/``|theta|`` >= ``ATTITUDE_LIMIT`` (the vehicle has flipped).
    """
    bad = (np.abs(state[..., 0]) >= ATTITUDE_LIMIT) | (np.abs(state[..., 1]) >= ATTITUDE_LIMIT)
    for i in range(12):
        x = state[..., i]
        bad = bad | (np.abs(x) >= DIVERGENCE_LIMIT) | np.isnan(x)
    return bad
