"""Point-mass agents under the APF-SMC law (4.83).

Each agent is a double integrator ``x_i'' = u_i`` (m, m/s^2) driven by

    s_i = x_i' + grad_{x_i} V_i,        u_i = -K sat(s_i / phi_b)      # (4.83)

element-wise, with ``K = (Kx, Ky, Kz)`` (m/s^2) and boundary-layer width
``phi_b`` (m/s); ``sat`` clips to [-1, 1]. On the sliding surface ``s = 0`` the
agents follow the gradient flow ``x' = -grad V``, which comes to rest at a
minimum of the swarm potential.

Time stepping: the control is computed from the state at ``t_k = k dt`` and
held over the step (zero-order hold); the double integrator is then integrated
exactly for constant ``u``: ``x += v dt + u dt^2 / 2``, ``v += u dt``.

Planar swarms (``planar=True``) keep 3 components: ``z`` stays at its initial
value, its velocity and control are 0. Distances in the potential remain 3-D,
so put the nodes in the agents' plane.

Dead agents (``alive_fn(t)[i]`` False) drop out where they are: zero control,
zero velocity, position held; they neither feel nor are felt by the others
(see :mod:`quadswarm_cli.multiagent.apf`). An agent that comes back alive resumes
from rest at that position.

Array convention: ``time (T,)``, ``pos (T, N, 3)``, ``vel (T, N, 3)``.
Pure numerics: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from quadswarm_cli.errors import ConfigError
from quadswarm_cli.multiagent.apf import APFGains, GradientMethod, gradient

__all__ = [
    "AliveFn",
    "NodesFn",
    "pointmass_control",
    "record_steps",
    "simulate_pointmass",
    "static_nodes",
]

#: ``nodes_fn(t) -> (nodes (M, 3) m, active (M,) bool)`` at time ``t`` (s).
NodesFn = Callable[[float], tuple[np.ndarray, np.ndarray]]
#: ``alive_fn(t) -> alive (N,) bool`` at time ``t`` (s).
AliveFn = Callable[[float], np.ndarray]


def static_nodes(nodes: np.ndarray, active: np.ndarray | None = None) -> NodesFn:
    """A :data:`NodesFn` for nodes that never move.

    Parameters
    ----------
    nodes : (M, 3)
        Node positions, m (M may be 0).
    active : (M,) bool, optional
        Active mask, default all active.
    """
    nodes = np.array(nodes, dtype=float).reshape(-1, 3)
    mask = np.ones(nodes.shape[0], dtype=bool) if active is None else np.array(active, dtype=bool)
    nodes.setflags(write=False)
    mask.setflags(write=False)
    return lambda t: (nodes, mask)


def record_steps(n_steps: int, every: int) -> np.ndarray:
    """Step indices that are recorded: ``0, every, 2 every, ...`` plus ``n_steps``.

    Returns
    -------
    (T,) int64, increasing, first 0, last ``n_steps``.
    """
    steps = np.arange(0, n_steps + 1, every, dtype=np.int64)
    if steps[-1] != n_steps:
        steps = np.append(steps, np.int64(n_steps))
    return steps


def pointmass_control(v: np.ndarray, grad: np.ndarray, K: np.ndarray, phi_b: float) -> np.ndarray:
    """APF-SMC control (4.83) for point masses.

    Parameters
    ----------
    v : (N, 3)
        Velocities, m/s.
    grad : (N, 3)
        ``grad_{x_i} V_i`` (PU/m, read as m/s), from :func:`~quadswarm_cli.multiagent.apf.gradient`.
    K : (3,)
        Discontinuous gains ``(Kx, Ky, Kz)``, m/s^2.
    phi_b : float
        Boundary-layer width, m/s.

    Returns
    -------
    (N, 3) control ``u``, m/s^2, ``|u| <= K`` element-wise.
    """
    s = v + grad  # (4.83) sliding variable
    return -np.asarray(K, dtype=float) * np.clip(s / phi_b, -1.0, 1.0)  # (4.83)


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} = {value!r} must be a finite number > 0", path=name)
    return value


def _check_count(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ConfigError(f"{name} = {value!r} must be an integer >= {minimum}", path=name)
    return int(value)


def simulate_pointmass(
    x0: np.ndarray,
    v0: np.ndarray,
    nodes_fn: NodesFn | np.ndarray,
    g: APFGains,
    K: np.ndarray,
    phi_b: float,
    dt: float,
    n_steps: int,
    every: int = 1,
    planar: bool = True,
    alive_fn: AliveFn | None = None,
    neighbour_radius: float | None = None,
    assignment: np.ndarray | None = None,
    *,
    gradient_method: GradientMethod = "auto",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly a swarm of point masses under APF-SMC (4.83).

    Parameters
    ----------
    x0 : (N, 3)
        Initial positions, m.
    v0 : (N, 3)
        Initial velocities, m/s (``z`` component forced to 0 when planar).
    nodes_fn : NodesFn or (M, 3) array
        Nodes and their active mask as a function of time, or fixed nodes.
    g : APFGains
        Potential gains.
    K : (3,)
        ``(Kx, Ky, Kz)``, m/s^2, >= 0.
    phi_b : float
        Boundary-layer width, m/s, > 0.
    dt : float
        Step, s, > 0.
    n_steps : int
        Number of steps, >= 0; the run covers ``[0, n_steps dt]``.
    every : int, default 1
        Record every ``every`` steps; t = 0 and the final step are always recorded.
    planar : bool, default True
        Hold ``z`` at its initial value.
    alive_fn : AliveFn, optional
        Which agents are alive at time t; default all, always.
    neighbour_radius : float, optional
        Communication radius, m (Fig 4.12).
    assignment : (N,) int, optional
        Node index per agent or -1 (Fig 4.13).
    gradient_method : {"auto", "dense", "pairs", "reference"}
        Passed to :func:`~quadswarm_cli.multiagent.apf.gradient`.

    Returns
    -------
    time : (T,)
        s, the recorded instants ``k dt`` for ``k`` in :func:`record_steps`.
    pos : (T, N, 3)
        Positions, m.
    vel : (T, N, 3)
        Velocities, m/s.
    """
    x = np.array(x0, dtype=np.float64)
    v = np.array(v0, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or v.shape != x.shape:
        raise ValueError(f"x0 and v0 must both have shape (N, 3), got {x.shape} and {v.shape}")
    n = x.shape[0]
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3,) or not np.all(np.isfinite(K)) or np.any(K < 0):
        raise ConfigError(f"K must be 3 finite numbers >= 0 (Kx, Ky, Kz), got {K!r}", path="K")
    phi_b = _check_positive("phi_b", phi_b)
    dt = _check_positive("dt", dt)
    n_steps = _check_count("n_steps", n_steps, 0)
    every = _check_count("every", every, 1)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise ConfigError("initial positions and velocities must be finite", path="x0")
    if callable(nodes_fn):
        get_nodes = nodes_fn
    else:
        get_nodes = static_nodes(nodes_fn)
    if assignment is not None:
        assignment = np.ascontiguousarray(assignment, dtype=np.int64)
    if planar:
        v[:, 2] = 0.0

    steps = record_steps(n_steps, every)
    time = steps * dt
    pos = np.empty((steps.size, n, 3))
    vel = np.empty((steps.size, n, 3))
    half_dt2 = 0.5 * dt * dt
    rec = 0
    for k in range(n_steps + 1):
        t = k * dt
        alive = None if alive_fn is None else np.asarray(alive_fn(t), dtype=bool)
        if alive is not None:
            v[~alive] = 0.0  # dead agents stop where they are
        if steps[rec] == k:
            pos[rec] = x
            vel[rec] = v
            rec += 1
        if k == n_steps:
            break
        nodes, active = get_nodes(t)
        grad = gradient(
            x, nodes, g, active, neighbour_radius, alive, assignment, method=gradient_method
        )
        u = pointmass_control(v, grad, K, phi_b)
        if planar:
            u[:, 2] = 0.0
        if alive is not None:
            u[~alive] = 0.0
        x += v * dt + u * half_dt2  # exact for u held over the step
        v += u * dt
    return time, pos, vel
