"""Point-mass agents under the APF-SMC law (4.83).

Each agent is a double integrator ``x_i'' = u_i`` (m, m/s^2) driven by

    s_i = x_i' + grad_{x_i} V_i,        u_i = -K sat(s_i / phi_b)      # (4.83)

element-wise, with ``K = (Kx, Ky, Kz)`` (m/s^2) and boundary-layer width
``phi_b`` (m/s); ``sat`` clips to [-1, 1]. On the sliding surface ``s = 0`` the
agents follow the gradient flow ``x' = -grad V``, which comes to rest at a
minimum of the swarm potential.

Time stepping (:func:`pointmass_step`): the control is computed from the state
at ``t_k = k dt`` and held over the step (zero-order hold); the double
integrator is then integrated exactly for constant ``u``:
``x += v dt + u dt^2 / 2``, ``v += u dt``. The time loop, nodes and events are
:func:`quadswarm_cli.multiagent.simulate.simulate_swarm`'s.

Array convention: ``x (N, 3)``, ``v (N, 3)``, recorded ``pos (T, N, 3)``.
Pure numerics: no I/O.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pointmass_control", "pointmass_step", "record_steps"]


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


def pointmass_step(x: np.ndarray, v: np.ndarray, u: np.ndarray, dt: float) -> None:
    """Advance positions ``x`` and velocities ``v (N, 3)`` in place by ``dt`` (s) under
    the control ``u (N, 3)`` (m/s^2) held over the step: exact for a double integrator."""
    x += v * dt + u * (0.5 * dt * dt)
    v += u * dt
