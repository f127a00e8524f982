"""Safety and performance metrics of a swarm run beyond the thesis's (pure numpy/scipy).

Inputs follow :mod:`quadswarm_cli.multiagent.metrics`: ``time (T,)`` s,
``pos``/``vel (T, N, 3)``, ``alive (T, N)`` bool, ``nodes (T, M, 3)``,
``node_mask (T, M)`` bool. Only live agents count.

* **Ellipsoidal separation** (downwash): every agent is an axis-aligned
  ellipsoid with horizontal radius ``r_h`` and vertical radius ``r_v``; two
  agents' ellipsoids overlap iff ``sqrt((dx^2 + dy^2) / (2 r_h)^2 + dz^2 /
  (2 r_v)^2) < 1``. :func:`ellipsoid_clearance` is that normalised distance of
  the closest pair per frame (``> 1``: clear), computed exactly as a nearest
  neighbour in coordinates with z scaled by ``r_h / r_v``.
* **Formation error**: the mean over active nodes of the distance from the node
  to its nearest live agent, per frame (:func:`formation_error`).
* **Time to re-form** after a failure: from the failure until every active
  node is occupied and every live agent is slower than the settle speed, for
  the rest of the run (:func:`reform_time`; -1 if the run does not end so).
* **Algebraic connectivity**: ``lambda_2`` of the Laplacian of the
  communication graph of the live agents (edges between agents within the
  communication radius; every pair without one), per sampled frame
  (:func:`algebraic_connectivity`); 0 iff the graph is disconnected.
* **Stuck agents** (local minima of the potential): live agents slower than a
  speed for at least a hold time while farther than a distance from every
  active node and from every other live agent (:func:`stuck_agents`). The
  second condition keeps the outer agents of an aggregate at rest (held in place
  by their neighbours, an equilibrium the thesis wants) from counting; an agent
  resting alone away from the nodes is what a trap looks like.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from quadswarm_cli.multiagent import metrics

#: frames at most on which lambda_2 is computed (evenly spaced, the last included)
CONNECTIVITY_FRAMES = 100
#: above this many live agents lambda_2 uses a sparse shift-invert eigensolver
DENSE_LAPLACIAN_MAX = 300


def _nearest_other(pos: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """``(T, N)``: each live agent's distance to its nearest other live agent (``inf``
    when alone or dead): every pair of a block of frames at once up to
    :data:`~quadswarm_cli.multiagent.metrics.DENSE_MAX_AGENTS` agents (as the
    metrics module does), else a k-d tree per frame."""
    T, n = pos.shape[:2]
    out = np.full((T, n), np.inf)
    if n > metrics.DENSE_MAX_AGENTS:
        for k in range(T):
            idx = np.flatnonzero(alive[k])
            if idx.size >= 2:
                p = pos[k, idx]
                out[k, idx] = cKDTree(p).query(p, k=2)[0][:, 1]
        return out
    other = ~np.eye(n, dtype=bool)
    for b in metrics.frame_chunks(T, 3 * n * n):
        dist = np.linalg.norm(pos[b, :, None, :] - pos[b, None, :, :], axis=-1)
        both = alive[b, :, None] & alive[b, None, :] & other
        out[b] = np.where(both, dist, np.inf).min(axis=2, initial=np.inf)
    return out


def ellipsoid_clearance(pos: np.ndarray, alive: np.ndarray, r_h: float, r_v: float
                        ) -> np.ndarray:
    """``(T,)``: per frame, the normalised ellipsoidal distance of the closest live pair
    (``inf`` with fewer than two live agents)."""
    scale = np.array([1.0, 1.0, r_h / r_v]) / (2.0 * r_h)
    return metrics.min_pairwise_distance(pos * scale, alive)


def formation_error(node_distance: np.ndarray) -> np.ndarray:
    """``(T,)`` m: the mean over active nodes of each node's distance to its nearest live
    agent (``node_distance (T, M)``, NaN for inactive nodes); NaN with no active node."""
    d = np.where(np.isfinite(node_distance), node_distance, np.nan)
    out = np.full(d.shape[0], np.nan)
    some = ~np.all(np.isnan(d), axis=1) if d.shape[1] else np.zeros(d.shape[0], bool)
    out[some] = np.nanmean(d[some], axis=1)
    return out


def reform_time(time: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                node_distance: np.ndarray, failure_time: float, occupancy_radius: float,
                settle_speed: float) -> float:
    """Seconds from ``failure_time`` until the swarm has re-formed for good: the start of
    the final stretch of recorded frames (to the end of the run) in which every active
    node has a live agent within ``occupancy_radius`` and every live agent is slower
    than ``settle_speed``; -1 if the run does not end so. A failure that disturbs
    nothing re-forms in 0 s."""
    speed = np.linalg.norm(vel, axis=-1)
    calm = np.all((speed < settle_speed) | ~alive, axis=1)
    held = np.all(np.isnan(node_distance) | (node_distance <= occupancy_radius), axis=1)
    ok = calm & held & (time >= failure_time)
    if not ok.size or not ok[-1]:
        return -1.0
    bad = np.flatnonzero(~ok)
    first = bad[-1] + 1 if bad.size else 0
    return float(max(time[first] - failure_time, 0.0))


def _laplacian_lambda2(points: np.ndarray, radius: float | None) -> float:
    n = len(points)
    if n < 2:
        return 0.0
    if radius is None:  # everybody hears everybody: the complete graph
        return float(n)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    if n <= DENSE_LAPLACIAN_MAX:
        a = np.zeros((n, n))
        a[pairs[:, 0], pairs[:, 1]] = a[pairs[:, 1], pairs[:, 0]] = 1.0
        lap = np.diag(a.sum(axis=1)) - a
        return float(max(np.linalg.eigvalsh(lap)[1], 0.0))
    from scipy.sparse import coo_matrix, diags
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse.linalg import eigsh

    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    a = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n)).tocsr()
    if connected_components(a, directed=False)[0] > 1:
        return 0.0
    lap = (diags(np.asarray(a.sum(axis=1)).ravel()) - a).tocsc()
    vals = eigsh(lap, k=2, sigma=-1e-3, which="LM", return_eigenvectors=False)
    return float(max(np.sort(vals)[1], 0.0))


def connectivity_frames(n_frames: int, limit: int = CONNECTIVITY_FRAMES) -> np.ndarray:
    """Indices of the frames on which :func:`algebraic_connectivity` is evaluated."""
    if n_frames <= limit:
        return np.arange(n_frames)
    return np.unique(np.linspace(0, n_frames - 1, limit).round().astype(int))


def algebraic_connectivity(pos: np.ndarray, alive: np.ndarray, radius: float | None,
                           frames: np.ndarray) -> np.ndarray:
    """``lambda_2`` of the communication graph of the live agents at each of ``frames``."""
    return np.array([_laplacian_lambda2(pos[k, alive[k]], radius) for k in frames])


def stuck_agents(time: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                 agent_node_distance: np.ndarray, neighbour_distance: np.ndarray,
                 speed: float, hold: float, distance: float) -> np.ndarray:
    """``(N,)`` s: for each agent the start of its first stretch of at least ``hold``
    seconds alive, slower than ``speed``, farther than ``distance`` from every active
    node and from every other live agent; -1 for agents never stuck.
    ``agent_node_distance`` and ``neighbour_distance (T, N)`` are each agent's distance
    to its nearest active node and nearest live agent (``inf`` if none)."""
    slow = ((np.linalg.norm(vel, axis=-1) < speed) & alive
            & (agent_node_distance > distance) & (neighbour_distance > distance))
    out = np.full(slow.shape[1], -1.0)
    for i in np.flatnonzero(slow.any(axis=0)):
        start = None
        for k in range(slow.shape[0]):
            if not slow[k, i]:
                start = None
                continue
            start = k if start is None else start
            if time[k] - time[start] >= hold:
                out[i] = time[start]
                break
    return out


def neighbour_distance(pos: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """``(T, N)`` m: each live agent's distance to its nearest other live agent (``inf``
    when alone or dead)."""
    return _nearest_other(pos, alive)


def agent_node_distance(pos: np.ndarray, nodes: np.ndarray, node_mask: np.ndarray
                        ) -> np.ndarray:
    """``(T, N)`` m: each agent's distance to its nearest active node (``inf`` if none).
    ``nodes (T, M, 3)``, ``node_mask (T, M)``."""
    T, n = pos.shape[:2]
    m = nodes.shape[1]
    out = np.full((T, n), np.inf)
    if n > metrics.DENSE_MAX_AGENTS or m > metrics.DENSE_MAX_AGENTS:
        for k in range(T):
            active = nodes[k, node_mask[k]]
            if len(active):
                out[k] = cKDTree(active).query(pos[k])[0]
        return out
    for b in metrics.frame_chunks(T, 3 * n * m):
        dist = np.linalg.norm(pos[b, :, None, :] - nodes[b, None, :, :], axis=-1)
        out[b] = np.where(node_mask[b, None, :], dist, np.inf).min(axis=2, initial=np.inf)
    return out


class SafetyMetrics:
    """The series and scalars of one run (see the module docstring).

    ``ellipsoid_clearance (T,)``, ``formation_error (T,)`` m, ``connectivity_frames
    (C,)`` indices and ``connectivity (C,)`` lambda_2 there, ``stuck_since (N,)`` s
    (-1: never), ``reform_time`` s after the first failure (-1: never; ``None``
    without failures); :meth:`scalars` for ``/metrics`` and ``expect:``.
    """

    def __init__(self, ellipsoid_clearance: np.ndarray, formation_error: np.ndarray,
                 connectivity_frames: np.ndarray, connectivity: np.ndarray,
                 stuck_since: np.ndarray, reform_time: float | None):
        self.ellipsoid_clearance = ellipsoid_clearance
        self.formation_error = formation_error
        self.connectivity_frames = connectivity_frames
        self.connectivity = connectivity
        self.stuck_since = stuck_since
        self.reform_time = reform_time

    def scalars(self) -> dict[str, float | int]:
        ec = self.ellipsoid_clearance
        fe = self.formation_error
        out: dict[str, float | int] = {
            "ellipsoid_clearance": float(ec.min()) if ec.size else float("inf"),
            "ellipsoid_violations": int(np.sum(ec < 1.0)),
            "formation_error": float(fe[-1]) if fe.size and np.isfinite(fe[-1]) else 0.0,
            "lambda2_min": float(self.connectivity.min()) if self.connectivity.size else 0.0,
            "connected_fraction": float(np.mean(self.connectivity > 1e-9))
            if self.connectivity.size else 0.0,
            "stuck_agents": int(np.sum(self.stuck_since >= 0)),
        }
        if self.reform_time is not None:
            out["reform_time"] = self.reform_time
        return out


def safety_metrics(time: np.ndarray, pos: np.ndarray, vel: np.ndarray, alive: np.ndarray,
                   nodes: np.ndarray, node_mask: np.ndarray, node_distance: np.ndarray, *,
                   ellipsoid: tuple[float, float], radius: float | None,
                   occupancy_radius: float, settle_speed: float, stuck_speed: float,
                   stuck_hold: float, stuck_distance: float,
                   failure_times: tuple[float, ...] = ()) -> SafetyMetrics:
    """Every metric of this module for one run (``node_distance (T, M)`` from
    :func:`quadswarm_cli.multiagent.metrics.node_distances`)."""
    frames = connectivity_frames(len(time))
    return SafetyMetrics(
        ellipsoid_clearance=ellipsoid_clearance(pos, alive, *ellipsoid),
        formation_error=formation_error(node_distance),
        connectivity_frames=frames,
        connectivity=algebraic_connectivity(pos, alive, radius, frames),
        stuck_since=stuck_agents(time, vel, alive, agent_node_distance(pos, nodes, node_mask),
                                 neighbour_distance(pos, alive), stuck_speed, stuck_hold,
                                 stuck_distance),
        reform_time=reform_time(time, vel, alive, node_distance, min(failure_times),
                                occupancy_radius, settle_speed) if failure_times else None)
