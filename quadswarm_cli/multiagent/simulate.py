"""One swarm run: point masses or quadcopters under APF-SMC (4.83), with nodes and events.

Pure numerics (no I/O). Per step ``k`` (time ``t = k dt``):

1. failures due by ``t`` take effect: the agent is no longer alive: it feels
   nobody and nobody feels it (:mod:`quadswarm_cli.multiagent.apf`), and it is sent
   out in -z: its law becomes ``u = -K sat((x' - v_out) / phi_b)`` with
   ``v_out = (0, 0, -fail_speed)`` (planar point masses: ``v_out = 0``, they stop);
2. the waypoint node advances when a live agent is within the switching radius;
3. ``grad V`` (4.6)-(4.8) at every live agent, plus the obstacles' repulsion
   (:mod:`quadswarm_cli.multiagent.obstacles`), the control (4.83), held over the
   step. With an imperfect communication model (:mod:`quadswarm_cli.multiagent.comm`)
   the agents exchange positions first and each feels its neighbours at its
   records of them; with perfect communication (the default) the neighbours'
   current positions, on the original code path;
4. point masses: exact double-integrator step
   (:func:`~quadswarm_cli.multiagent.pointmass.pointmass_step`); quadcopters:
   :func:`~quadswarm_cli.flight.simulate.position_controlled_step` (outer loop
   (2.7)/(2.8) plus attitude SMC (2.6), RK4 or Euler).

Recorded every ``every`` steps plus the last: ``time (T,)``, ``position``
and ``velocity (T, N, 3)``, ``alive (T, N)``, ``nodes (T, M, 3)`` and
``node_active (T, M)``, and for quadcopters ``attitude (T, N, 3)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadswarm_cli.controllers import Law
from quadswarm_cli.flight.params import Vehicle
from quadswarm_cli.flight.simulate import position_controlled_step
from quadswarm_cli.multiagent import obstacles as obstacle_field
from quadswarm_cli.multiagent.apf import PAIRS_MIN_AGENTS, APFGains, NeighbourList, gradient
from quadswarm_cli.multiagent.comm import CommModel, LinkState
from quadswarm_cli.multiagent.obstacles import Obstacles
from quadswarm_cli.multiagent.pointmass import pointmass_control, pointmass_step, record_steps


@dataclass(frozen=True)
class NodePlan:
    """Where the nodes are at every step.

    ``positions (n_steps+1, M, 3)`` and ``active (n_steps+1, M)`` for fixed and
    moving nodes; for waypoints ``positions`` is None and ``waypoints (W, 3)``
    are visited in order, one active node at a time.
    """

    positions: np.ndarray | None
    active: np.ndarray | None
    waypoints: np.ndarray | None = None
    switch_radius: float = 1.0

    @property
    def m(self) -> int:
        return 1 if self.waypoints is not None else self.positions.shape[1]


@dataclass(frozen=True)
class SwarmSetup:
    """Plain numbers for one run (built from a config by the runner)."""

    model: str  # "pointmass" | "quadcopter"
    x0: np.ndarray  # (N, 3)
    apf: APFGains
    K: np.ndarray  # (3,)
    phi_b: float
    dt: float
    n_steps: int
    nodes: NodePlan
    every: int = 1
    planar: bool = False
    failures: tuple[tuple[int, float], ...] = ()
    fail_speed: float = 1.0
    neighbour_radius: float | None = None
    assignment: np.ndarray | None = None
    vehicle: Vehicle | None = None
    gains: np.ndarray | None = None  # (N, P) for quadcopters, P from the controller
    attitude_boundary_layer: float = 0.0
    law: Law | None = None  # the quadcopters' attitude controller; None: SMC as above
    use_rk4: bool = True
    v0: np.ndarray | None = None  # (N, 3) initial velocities of point masses; None: at rest
    obstacles: Obstacles | None = None
    comm: CommModel | None = None  # None or perfect: every neighbour's current position


@dataclass(frozen=True)
class SwarmResult:
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    alive: np.ndarray
    nodes: np.ndarray
    node_active: np.ndarray
    attitude: np.ndarray | None
    waypoint_reached_time: np.ndarray | None  # (W,), -1 = not reached
    diverged: np.ndarray  # (N,) bool, quadcopters that left the model's validity
    links: dict | None = None  # LinkState.scalars() of an imperfect communication model


def simulate_swarm(
    setup: SwarmSetup, on_progress: Callable[[int, int], None] | None = None
) -> SwarmResult:
    """Run the swarm; ``on_progress(k, n_steps)`` is called about 100 times."""
    n = setup.x0.shape[0]
    dt = setup.dt
    quad = setup.model == "quadcopter"
    if quad:
        states = np.zeros((n, 12))
        states[:, 3:6] = setup.x0
        Wr = np.zeros(n)
        ok = np.ones(n, dtype=bool)
        Ua = np.zeros((n, 4))
        gains = np.ascontiguousarray(setup.gains, dtype=np.float64)
        mem = None if setup.law is None else setup.law.memory(n)  # controller state
    else:
        x = setup.x0.astype(np.float64).copy()
        v = np.zeros_like(x) if setup.v0 is None else np.array(setup.v0, dtype=np.float64)
        if setup.planar:
            v[:, 2] = 0.0
    alive = np.ones(n, dtype=bool)
    fail_at = np.full(n, np.inf)
    for agent, t_fail in setup.failures:
        fail_at[agent] = min(fail_at[agent], t_fail)
    v_out = np.array([0.0, 0.0, 0.0 if setup.planar else -setup.fail_speed])

    plan = setup.nodes
    wp = plan.waypoints
    w_index = 0
    reached = None if wp is None else np.full(wp.shape[0], -1.0)
    m = plan.m

    steps = record_steps(setup.n_steps, setup.every)
    T = steps.size
    rec_pos = np.empty((T, n, 3))
    rec_vel = np.empty((T, n, 3))
    rec_alive = np.empty((T, n), dtype=bool)
    rec_nodes = np.empty((T, m, 3))
    rec_active = np.empty((T, m), dtype=bool)
    rec_att = np.empty((T, n, 3)) if quad else None
    report_every = max(1, setup.n_steps // 100)
    neighbours = None  # a Verlet list where gradient() takes the cKDTree pairs path
    if setup.neighbour_radius is not None and n >= PAIRS_MIN_AGENTS:
        neighbours = NeighbourList(setup.neighbour_radius)
    links = None
    if setup.comm is not None and not setup.comm.perfect:
        links = LinkState(setup.comm, setup.x0, setup.n_steps)
    obs = setup.obstacles if setup.obstacles is not None and setup.obstacles.count else None
    rec = 0
    for k in range(setup.n_steps + 1):
        t = k * dt
        alive &= fail_at > t + 1e-12
        pos = states[:, 3:6] if quad else x
        vel = states[:, 9:12] if quad else v
        if wp is not None:
            target = wp[w_index]
            d = np.linalg.norm(pos[alive] - target, axis=1) if alive.any() else np.array([])
            if reached[w_index] < 0 and d.size and d.min() <= plan.switch_radius:
                reached[w_index] = t
                w_index = min(w_index + 1, wp.shape[0] - 1)
            nodes = wp[w_index][None, :]
            active = np.ones(1, dtype=bool)
        else:
            nodes = plan.positions[k]
            active = plan.active[k]
        if steps[rec] == k:
            rec_pos[rec] = pos
            rec_vel[rec] = vel
            rec_alive[rec] = alive
            rec_nodes[rec] = nodes
            rec_active[rec] = active
            if quad:
                rec_att[rec] = states[:, 0:3]
            rec += 1
        if k == setup.n_steps:
            break
        if links is None:
            grad = gradient(
                pos, nodes, setup.apf, active, setup.neighbour_radius, alive, setup.assignment,
                neighbours=neighbours,
            )
        else:
            grad = links.step(k, pos, nodes, setup.apf, active, setup.neighbour_radius,
                              alive, setup.assignment)
        if obs is not None:
            obstacle_field.gradient(pos, obs, alive, grad)
        u = pointmass_control(vel, grad, setup.K, setup.phi_b)
        dead = ~alive
        if dead.any():
            u[dead] = pointmass_control(vel[dead], -v_out[None, :], setup.K, setup.phi_b)
        if quad:
            position_controlled_step(
                states,
                u,
                gains,
                Wr,
                setup.vehicle,
                dt,
                setup.attitude_boundary_layer,
                setup.use_rk4,
                ok,
                Ua,
                setup.law,
                mem,
            )
        else:
            if setup.planar:
                u[:, 2] = 0.0
            pointmass_step(x, v, u, dt)
        if on_progress is not None and k % report_every == 0:
            on_progress(k, setup.n_steps)
    if on_progress is not None:
        on_progress(setup.n_steps, setup.n_steps)
    return SwarmResult(
        time=steps * dt,
        position=rec_pos,
        velocity=rec_vel,
        alive=rec_alive,
        nodes=rec_nodes,
        node_active=rec_active,
        attitude=rec_att,
        waypoint_reached_time=reached,
        diverged=~ok if quad else np.zeros(n, dtype=bool),
        links=None if links is None else links.scalars(),
    )
