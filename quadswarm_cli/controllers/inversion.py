"""What every controller here shares: the inversion of (2.1) used by (2.6).

A controller chooses a *virtual acceleration* per channel ``v = [z'', phi'',
theta'', psi'']`` (its feedback law plus the reference's feed-forward); the
inversion turns it into the inputs that give those accelerations under (2.1),
compensating gravity and the tilt in U1 and the gyroscopic and inertia-coupling
terms in U2-U4. This is (2.6) with the reaching law taken out, so SMC and PID
differ in the feedback law only.
"""

from __future__ import annotations


def invert(state, Wr, p, U, trig):
    """Inputs ``U (..., 4)`` realising the virtual accelerations held in ``U`` (in place).

    ``U[..., 0]`` is ``z''`` (m/s^2), ``U[..., 1:4]`` the angular accelerations (rad/s^2);
    ``trig`` is :func:`~quadswarm_cli.flight.model.angle_trig` of ``state``, ``Wr`` the
    residual rotor speed (2.4), ``p`` the vehicle.
    """
    dphi = state[..., 6]
    dtheta = state[..., 7]
    dpsi = state[..., 8]
    # (2.6), with the fixes of docs/model.md
    U[..., 0] = p.m / (trig[1] * trig[3]) * (U[..., 0] + p.g)  # cos phi cos theta
    U[..., 1] = (U[..., 1] + p.a2 * dtheta * Wr - p.a1 * dtheta * dpsi) / p.b1
    U[..., 2] = (U[..., 2] - p.a4 * dphi * Wr - p.a3 * dphi * dpsi) / p.b2
    U[..., 3] = (U[..., 3] - p.a5 * dphi * dtheta) / p.b3
