"""Static obstacles in the APF: spheres and vertical cylinders (docs/model.md section 5).

Each obstacle ``o`` has a surface and a repulsive potential that acts within an
influence distance ``rho0`` of it (the classic form of Khatib 1986):

    U_o(x) = 0.5 eta (1/rho - 1/rho0)^2     for rho < rho0,   0 beyond,

with ``rho`` the distance from ``x`` to the surface:

* sphere (centre ``c (3,)``, radius ``R``): ``rho = |x - c| - R``,
  ``grad rho = (x - c) / |x - c|``;
* vertical cylinder (axis through ``(c_x, c_y)``, radius ``R``, unbounded in z):
  ``rho = |(x - c)_xy| - R``, ``grad rho = ((x - c)_x, (x - c)_y, 0) / |(x - c)_xy|``.

Its gradient, added to ``grad_{x_i} V_i`` of (4.6) in the law (4.83):

    grad U_o = -eta (1/rho - 1/rho0) / rho^2 * grad rho     for rho < rho0, else 0,

which points into the obstacle, so ``x' = -grad V`` pushes away from it.
``U_o`` and its gradient are continuous at ``rho = rho0``; they grow without
bound as ``rho -> 0``. To stay finite (an agent the bounded law (4.83) could
not hold off, or one that starts too close), ``rho`` is taken as at least
``RHO_MIN_FRACTION rho0`` (so the push inside an obstacle is the one at its
surface's edge, outwards); at the centre (or on the axis) ``grad rho`` is
taken as 0.

Obstacles are plain arrays (:class:`Obstacles`): ``kind (K,)`` 0 = sphere,
1 = cylinder; ``center (K, 3)`` (a cylinder's z unused); ``radius``, ``eta``,
``rho0 (K,)``. Units: m; ``eta`` in PU m^2, so the gradient is in PU/m (m/s).

:func:`gradient_reference` (numpy, the definition) and :func:`gradient` (numba,
serial, O(N K)) are held equal by a test; :func:`clearance` is the distance of
every agent to every surface (``rho``, negative inside).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["CYLINDER", "KINDS", "Obstacles", "RHO_MIN_FRACTION", "SPHERE", "clearance",
           "clearance_series", "collision_events",
           "gradient", "gradient_reference", "potential"]

SPHERE = 0
CYLINDER = 1
KINDS = {"sphere": SPHERE, "cylinder": CYLINDER}
#: rho is clamped at this fraction of rho0 (finite force at and inside the surface)
RHO_MIN_FRACTION = 1e-3


@dataclass(frozen=True)
class Obstacles:
    """``K`` static obstacles as arrays (see the module docstring)."""

    kind: np.ndarray  # (K,) int64
    center: np.ndarray  # (K, 3)
    radius: np.ndarray  # (K,)
    eta: np.ndarray  # (K,)
    rho0: np.ndarray  # (K,)

    @property
    def count(self) -> int:
        return int(self.kind.shape[0])

    @classmethod
    def of(cls, items: list[tuple[str, tuple[float, ...], float, float, float]]) -> Obstacles:
        """From ``(kind, center, radius, eta, rho0)`` tuples (a cylinder's centre (x, y))."""
        centers = np.zeros((len(items), 3))
        for k, (_, c, _, _, _) in enumerate(items):
            centers[k, : len(c)] = c
        return cls(kind=np.array([KINDS[i[0]] for i in items], dtype=np.int64),
                   center=centers, radius=np.array([i[2] for i in items], dtype=float),
                   eta=np.array([i[3] for i in items], dtype=float),
                   rho0=np.array([i[4] for i in items], dtype=float))


def _offsets(x: np.ndarray, obs: Obstacles) -> np.ndarray:
    """(N, K, 3): ``x_i - c_k``, z zeroed for cylinders."""
    d = x[:, None, :] - obs.center[None, :, :]
    d[:, obs.kind == CYLINDER, 2] = 0.0
    return d


def clearance(x: np.ndarray, obs: Obstacles) -> np.ndarray:
    """(N, K) m: the distance ``rho`` from each position ``x (N, 3)`` to each obstacle's
    surface (negative inside)."""
    return np.linalg.norm(_offsets(np.asarray(x, dtype=float), obs), axis=-1) - obs.radius


def potential(x: np.ndarray, obs: Obstacles) -> np.ndarray:
    """(N,) PU: ``sum_k U_k(x_i)`` (with the clamp of the module docstring)."""
    rho = np.maximum(clearance(x, obs), RHO_MIN_FRACTION * obs.rho0)
    u = 0.5 * obs.eta * (1.0 / rho - 1.0 / obs.rho0) ** 2
    return np.sum(np.where(rho < obs.rho0, u, 0.0), axis=1)


def gradient_reference(x: np.ndarray, obs: Obstacles, alive: np.ndarray | None = None
                       ) -> np.ndarray:
    """(N, 3) PU/m: ``sum_k grad U_k(x_i)``, plain numpy; zero rows for dead agents."""
    x = np.asarray(x, dtype=float)
    d = _offsets(x, obs)
    dist = np.linalg.norm(d, axis=-1)  # (N, K)
    rho = np.maximum(dist - obs.radius, RHO_MIN_FRACTION * obs.rho0)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(dist[..., None] > 0, d / dist[..., None], 0.0)
    mag = np.where(rho < obs.rho0, -obs.eta * (1.0 / rho - 1.0 / obs.rho0) / (rho * rho), 0.0)
    out = np.sum(mag[..., None] * unit, axis=1)
    if alive is not None:
        out[~np.asarray(alive, dtype=bool)] = 0.0
    return out


@njit(cache=True)
def _gradient_add(x, alive, kind, center, radius, eta, rho0, out):
    n = x.shape[0]
    for i in range(n):
        if not alive[i]:
            continue
        for k in range(kind.shape[0]):
            d0 = x[i, 0] - center[k, 0]
            d1 = x[i, 1] - center[k, 1]
            d2 = 0.0 if kind[k] == CYLINDER else x[i, 2] - center[k, 2]
            dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            rho = max(dist - radius[k], RHO_MIN_FRACTION * rho0[k])
            if rho >= rho0[k] or dist == 0.0:
                continue
            f = -eta[k] * (1.0 / rho - 1.0 / rho0[k]) / (rho * rho) / dist
            out[i, 0] += f * d0
            out[i, 1] += f * d1
            out[i, 2] += f * d2


def gradient(x: np.ndarray, obs: Obstacles, alive: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Add ``sum_k grad U_k(x_i)`` to ``out (N, 3)`` in place (numba, O(N K)); dead agents
    get nothing. Equal to :func:`gradient_reference`. Returns ``out``."""
    _gradient_add(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(alive),
                  obs.kind, obs.center, obs.radius, obs.eta, obs.rho0, out)
    return out


# ----------------------------------------------------------------------------- metrics
# On recorded frames, live agents only (as multiagent/metrics.py).


def clearance_series(pos: np.ndarray, alive: np.ndarray, obs: Obstacles) -> np.ndarray:
    """``(T,)`` m: per frame the smallest clearance of a live agent to any obstacle surface
    (negative: inside; ``inf`` without obstacles or live agents). ``pos (T, N, 3)``,
    ``alive (T, N)``."""
    out = np.full(pos.shape[0], np.inf)
    if not obs.count:
        return out
    for k in range(pos.shape[0]):
        if alive[k].any():
            out[k] = clearance(pos[k, alive[k]], obs).min()
    return out


def collision_events(pos: np.ndarray, alive: np.ndarray, obs: Obstacles,
                     margin: float) -> int:
    """Number of times a live agent comes closer than ``margin`` (m, strict) to an
    obstacle's surface: an (agent, obstacle) pair in contact over several frames counts
    once; leaving contact (or dying) and coming back counts again."""
    if not obs.count or not pos.shape[0]:
        return 0
    events = 0
    prev = np.zeros((pos.shape[1], obs.count), dtype=bool)
    for k in range(pos.shape[0]):
        contact = (clearance(pos[k], obs) < margin) & alive[k][:, None]
        events += int(np.count_nonzero(contact & ~prev))
        prev = contact
    return events
