"""Swarm metrics from recorded trajectories (pure numpy / scipy, no I/O).

Inputs follow the project array convention:

``time (T,)`` s; ``pos (T, N, 3)`` m; ``vel (T, N, 3)`` m/s; ``alive (T, N)``
bool (``None``: everybody alive); ``nodes (T, M, 3)`` m, or ``(M, 3)`` for
fixed nodes; ``node_mask (T, M)`` or ``(M,)`` bool of active nodes (``None``:
all active).

Only live agents count everywhere. Metrics see the recorded frames only: an
event between two recorded samples is not seen, so record densely enough.
Large swarms are handled frame by frame with :class:`scipy.spatial.cKDTree`
instead of O(N^2) memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "RoleCheck",
    "SwarmMetrics",
    "centroid_offset",
    "closest_approach",
    "collision_events",
    "excursion",
    "min_pairwise_distance",
    "node_distances",
    "node_holders",
    "nodes_occupied",
    "role_checks",
    "settle_time",
    "swarm_metrics",
]

#: Above this many agents, pair metrics use a cKDTree per frame.
DENSE_MAX_AGENTS = 200
_BUDGET = 4_000_000  # float64 elements per vectorised chunk


def _alive(alive: np.ndarray | None, t: int, n: int) -> np.ndarray:
    if alive is None:
        return np.ones((t, n), dtype=bool)
    alive = np.asarray(alive, dtype=bool)
    if alive.shape != (t, n):
        raise ValueError(f"alive must have shape ({t}, {n}), got {alive.shape}")
    return alive


def _pos(pos: np.ndarray) -> np.ndarray:
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError(f"pos must have shape (T, N, 3), got {pos.shape}")
    return pos


def _nodes(nodes: np.ndarray, node_mask: np.ndarray | None, t: int):
    nodes = np.asarray(nodes, dtype=float)
    if nodes.ndim == 2:
        nodes = np.broadcast_to(nodes, (t, *nodes.shape))
    if nodes.ndim != 3 or nodes.shape[0] != t or nodes.shape[2] != 3:
        raise ValueError(f"nodes must have shape (T, M, 3) or (M, 3), got {nodes.shape}")
    m = nodes.shape[1]
    if node_mask is None:
        mask = np.ones((t, m), dtype=bool)
    else:
        mask = np.broadcast_to(np.asarray(node_mask, dtype=bool), (t, m))
    return nodes, mask


def frame_chunks(t: int, per_frame: int):
    """Slices of ``t`` frames holding at most ``_BUDGET`` float64 elements each, at
    ``per_frame`` elements a frame: the blocks vectorised metrics work in."""
    step = max(1, _BUDGET // max(per_frame, 1))
    for lo in range(0, t, step):
        yield slice(lo, min(t, lo + step))


def min_pairwise_distance(pos: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """Smallest distance between two live agents, per frame.

    Parameters
    ----------
    pos : (T, N, 3)
        Positions, m.
    alive : (T, N) bool, optional

    Returns
    -------
    (T,) m; ``inf`` in frames with fewer than two live agents.
    """
    pos = _pos(pos)
    t, n, _ = pos.shape
    alive = _alive(alive, t, n)
    out = np.full(t, np.inf)
    if n < 2:
        return out
    if n <= DENSE_MAX_AGENTS:
        i, j = np.triu_indices(n, 1)
        for sl in frame_chunks(t, 3 * i.size):
            d = np.linalg.norm(pos[sl, i] - pos[sl, j], axis=-1)  # (t, P)
            d[~(alive[sl, i] & alive[sl, j])] = np.inf
            out[sl] = d.min(axis=1)
        return out
    for k in range(t):
        pts = pos[k, alive[k]]
        if pts.shape[0] >= 2:
            d, _ = cKDTree(pts).query(pts, k=2)
            out[k] = d[:, 1].min()
    return out


def closest_approach(
    time: np.ndarray, pos: np.ndarray, alive: np.ndarray | None = None
) -> tuple[float, float]:
    """Minimum over the run of :func:`min_pairwise_distance`, and when.

    Returns
    -------
    (d_min m, t_min s): the first time the minimum occurs; ``(inf, nan)`` if
    two agents were never alive together.
    """
    d = min_pairwise_distance(pos, alive)
    if not np.isfinite(d).any():
        return float("inf"), float("nan")
    k = int(np.argmin(d))
    return float(d[k]), float(np.asarray(time, dtype=float)[k])


def _contact_keys(pts: np.ndarray, idx: np.ndarray, radius: float, n: int) -> np.ndarray:
    """Sorted int64 keys ``i * n + j`` (i < j) of pairs strictly closer than radius."""
    if idx.size < 2:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(pts).query_pairs(np.nextafter(radius, 0.0), output_type="ndarray")
    gi, gj = idx[pairs[:, 0]], idx[pairs[:, 1]]
    lo, hi = np.minimum(gi, gj), np.maximum(gi, gj)
    return np.sort(lo.astype(np.int64) * n + hi)


def collision_events(pos: np.ndarray, alive: np.ndarray | None, radius: float) -> int:
    """Number of collision events: a live pair coming closer than ``radius``.

    A pair already closer than ``radius`` in the first frame counts once; a
    pair that stays in contact over several frames counts once; separating
    (to ``>= radius``, or one of them dying) and closing in again counts again.

    Parameters
    ----------
    pos : (T, N, 3)
        Positions, m.
    alive : (T, N) bool or None
    radius : float
        Collision distance, m (strict: ``d < radius``).

    Returns
    -------
    int
    """
    pos = _pos(pos)
    t, n, _ = pos.shape
    alive = _alive(alive, t, n)
    if n < 2 or t == 0 or not radius > 0:
        return 0
    if n <= DENSE_MAX_AGENTS:
        i, j = np.triu_indices(n, 1)
        events = 0
        prev = np.zeros(i.size, dtype=bool)
        for sl in frame_chunks(t, 3 * i.size):
            d = np.linalg.norm(pos[sl, i] - pos[sl, j], axis=-1)
            contact = (d < radius) & alive[sl, i] & alive[sl, j]  # (t, P)
            before = np.vstack([prev[None, :], contact[:-1]])
            events += int(np.count_nonzero(contact & ~before))
            prev = contact[-1]
        return events
    events = 0
    prev = np.zeros(0, dtype=np.int64)
    for k in range(t):
        idx = np.flatnonzero(alive[k])
        keys = _contact_keys(pos[k, idx], idx, radius, n)
        events += int(np.count_nonzero(~np.isin(keys, prev, assume_unique=True)))
        prev = keys
    return events


def node_distances(
    pos: np.ndarray,
    alive: np.ndarray | None,
    nodes: np.ndarray,
    node_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Distance from each node to its nearest live agent, per frame.

    Parameters
    ----------
    pos : (T, N, 3)
    alive : (T, N) bool or None
    nodes : (T, M, 3) or (M, 3)
    node_mask : (T, M) or (M,) bool, optional

    Returns
    -------
    (T, M) m; ``inf`` where no agent is alive, ``nan`` for inactive nodes.
    The final distances are ``node_distances(...)[-1]``.
    """
    pos = _pos(pos)
    t, n, _ = pos.shape
    alive = _alive(alive, t, n)
    nodes, mask = _nodes(nodes, node_mask, t)
    m = nodes.shape[1]
    out = np.full((t, m), np.inf)
    for sl in frame_chunks(t, 3 * n * m):
        d = np.linalg.norm(pos[sl, :, None, :] - nodes[sl, None, :, :], axis=-1)  # (t, N, M)
        d[~alive[sl]] = np.inf
        if n:
            out[sl] = d.min(axis=1)
    out[~mask] = np.nan
    return out


def _last_frame(pos, alive, nodes, node_mask):
    """``pos (N, 3)``, ``alive (N,)``, ``nodes (M, 3)``, ``mask (M,)`` of the final frame."""
    pos = _pos(pos)
    t, n, _ = pos.shape
    if t == 0:
        raise ValueError("pos has no frames")
    alive = _alive(alive, t, n)
    nodes, mask = _nodes(nodes, node_mask, t)
    return pos[-1], alive[-1], nodes[-1], mask[-1]


def _final_node_distances(pos, alive, nodes, node_mask) -> np.ndarray:
    p, a, nd, mk = _last_frame(pos, alive, nodes, node_mask)
    return node_distances(p[None], a[None], nd[None], mk[None])[0]


def _final_agent_node_distances(pos, alive, nodes, node_mask) -> np.ndarray:
    """(N, M) distances in the final frame; ``inf`` for dead agents and inactive nodes."""
    p, a, nd, mk = _last_frame(pos, alive, nodes, node_mask)
    d = np.linalg.norm(p[:, None, :] - nd[None, :, :], axis=-1)
    d[~a] = np.inf
    d[:, ~mk] = np.inf
    return d


def nodes_occupied(
    pos: np.ndarray,
    alive: np.ndarray | None,
    nodes: np.ndarray,
    tol: float,
    node_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Whether each node has a live agent within ``tol`` in the final frame.

    Returns
    -------
    (M,) bool; False for nodes inactive in the final frame.
    """
    d = _final_node_distances(pos, alive, nodes, node_mask)
    return np.nan_to_num(d, nan=np.inf) <= tol


def settle_time(
    time: np.ndarray, vel: np.ndarray, alive: np.ndarray | None = None, threshold: float = 1e-2
) -> float:
    """First recorded time after which every live agent's speed stays below ``threshold``.

    Parameters
    ----------
    time : (T,)
        s.
    vel : (T, N, 3)
        Velocities, m/s.
    alive : (T, N) bool, optional
    threshold : float
        Speed, m/s.

    Returns
    -------
    float, s: ``time[k]`` for the smallest ``k`` with all live speeds
    ``< threshold`` in frames ``k..T-1``; ``nan`` if the last frame is still
    moving.
    """
    vel = _pos(vel)
    t, n, _ = vel.shape
    alive = _alive(alive, t, n)
    moving = np.any((np.linalg.norm(vel, axis=-1) >= threshold) & alive, axis=1)  # (T,)
    if t == 0 or moving[-1]:
        return float("nan")
    last = np.flatnonzero(moving)
    k = 0 if last.size == 0 else int(last[-1]) + 1
    return float(np.asarray(time, dtype=float)[k])


def centroid_offset(
    pos: np.ndarray,
    alive: np.ndarray | None,
    nodes: np.ndarray,
    node_mask: np.ndarray | None = None,
) -> np.ndarray:
    """``|mean of live agents - mean of active nodes|`` per frame (Lemma 4.4.2).

    Returns
    -------
    (T,) m; ``nan`` where no agent is alive or no node is active.
    """
    pos = _pos(pos)
    t, n, _ = pos.shape
    alive = _alive(alive, t, n)
    nodes, mask = _nodes(nodes, node_mask, t)
    na = alive.sum(axis=1)
    nm = mask.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ca = np.einsum("tn,tnc->tc", alive.astype(float), pos) / na[:, None]
        cn = np.einsum("tm,tmc->tc", mask.astype(float), nodes) / nm[:, None]
    out = np.linalg.norm(ca - cn, axis=1)
    out[(na == 0) | (nm == 0)] = np.nan
    return out


@dataclass(frozen=True)
class SwarmMetrics:
    """All swarm metrics of one run.

    Attributes
    ----------
    min_distance : (T,)
        Smallest live pair distance per frame, m.
    closest_distance, closest_time : float
        Its minimum over the run (m) and when (s).
    collisions : int
        Collision events below ``collision_radius``.
    node_distance : (M,)
        Final distance from each node to its nearest live agent, m.
    occupied : (M,) bool
        Nodes with a live agent within ``occupied_tol`` at the end.
    settle_time : float
        s, ``nan`` if never settled.
    centroid_offset : (T,)
        Swarm centroid minus node centroid distance, m.
    """

    min_distance: np.ndarray
    closest_distance: float
    closest_time: float
    collisions: int
    node_distance: np.ndarray
    occupied: np.ndarray
    settle_time: float
    centroid_offset: np.ndarray


def swarm_metrics(
    time: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    alive: np.ndarray | None,
    nodes: np.ndarray,
    *,
    collision_radius: float,
    occupied_tol: float,
    speed_threshold: float,
    node_mask: np.ndarray | None = None,
) -> SwarmMetrics:
    """Compute every metric of this module for one run (shapes as in the module doc)."""
    dmin = min_pairwise_distance(pos, alive)
    finite = np.isfinite(dmin)
    if finite.any():
        k = int(np.argmin(dmin))
        closest = (float(dmin[k]), float(np.asarray(time)[k]))
    else:
        closest = (float("inf"), float("nan"))
    nd = _final_node_distances(pos, alive, nodes, node_mask)
    return SwarmMetrics(
        min_distance=dmin,
        closest_distance=closest[0],
        closest_time=closest[1],
        collisions=collision_events(pos, alive, collision_radius),
        node_distance=nd,
        occupied=np.nan_to_num(nd, nan=np.inf) <= occupied_tol,
        settle_time=settle_time(time, vel, alive, speed_threshold),
        centroid_offset=centroid_offset(pos, alive, nodes, node_mask),
    )


# ----------------------------------------------------------------------------- agent roles
# Which agent does what (the thesis's account of Fig 4.7). Agents and nodes are
# 0-based indices here, as in configs; every text meant for a person calls
# index i "Agent i+1" and node k "node k+1".


def node_holders(
    pos: np.ndarray,
    alive: np.ndarray | None,
    nodes: np.ndarray,
    node_mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest live agent to each node in the final frame, and its distance.

    Returns
    -------
    holder : (M,) int
        Agent index, ``-1`` for an inactive node or when nobody is alive.
    distance : (M,) m
        ``inf`` where ``holder`` is -1.
    """
    d = _final_agent_node_distances(pos, alive, nodes, node_mask)  # (N, M)
    n, m = d.shape
    holder = np.full(m, -1, dtype=np.int64)
    dist = np.full(m, np.inf)
    if n:
        best = np.argmin(d, axis=0)
        dist_best = d[best, np.arange(m)]
        ok = np.isfinite(dist_best)
        holder[ok] = best[ok]
        dist[ok] = dist_best[ok]
    return holder, dist


def _frame_at(time: np.ndarray, after: float) -> int:
    """Index of the first recorded frame at or after ``after`` s (the last frame if none)."""
    time = np.asarray(time, dtype=float)
    return min(int(np.searchsorted(time, after - 1e-9)), time.size - 1)


def excursion(time: np.ndarray, pos: np.ndarray, agent: int, after: float) -> tuple[float, float]:
    """How far ``agent`` gets from where it was at ``after`` (s), over the rest of the run.

    The reference frame is the first recorded frame at or after ``after``.

    Returns
    -------
    (largest distance m, final distance m), both from the reference position.
    """
    pos = _pos(pos)
    k0 = _frame_at(time, after)
    d = np.linalg.norm(pos[k0:, agent] - pos[k0, agent], axis=-1)
    return float(d.max()), float(d[-1])


@dataclass(frozen=True)
class RoleCheck:
    """One expectation about an agent's role: what was asked, what was seen, met or not."""

    name: str
    expected: str
    measured: str
    ok: bool


def _xyz(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(c):g}" for c in p) + ")"


def role_checks(
    time: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    alive: np.ndarray | None,
    nodes: np.ndarray,
    node_mask: np.ndarray | None = None,
    *,
    taken: tuple[tuple[int, int], ...] = (),
    stays: tuple[tuple[int, float, float], ...] = (),
    resettles: tuple[tuple[int, float, float], ...] = (),
    occupancy_radius: float,
    settle_speed: float,
) -> list[RoleCheck]:
    """Check which agent takes which node, which stays, which moves to a new rest.

    Parameters
    ----------
    time, pos, vel, alive, nodes, node_mask
        As in the module doc.
    taken : ``(node, agent)`` pairs
        At the end, ``agent`` is the live agent nearest to the active node
        ``node``, within ``occupancy_radius``.
    stays : ``(agent, after, within)``
        From ``after`` (s) to the end, ``agent`` stays alive and never gets
        farther than ``within`` (m) from where it was at ``after``.
    resettles : ``(agent, after, moves_more_than)``
        ``agent`` is alive at the end, ends more than ``moves_more_than`` (m)
        from where it was at ``after``, holds no node (every active node
        farther than ``occupancy_radius``) and moves slower than
        ``settle_speed`` (m/s): a new equilibrium in the swarm.

    Returns
    -------
    list of RoleCheck, in the order taken, stays, resettles.
    """
    pos = _pos(pos)
    vel = _pos(vel)
    t, n, _ = pos.shape
    alive = _alive(alive, t, n)
    nodes_t, mask = _nodes(nodes, node_mask, t)
    out: list[RoleCheck] = []
    holder, hdist = node_holders(pos, alive, nodes_t, mask)
    for node, agent in taken:
        where = _xyz(nodes_t[-1, node])
        who = "nobody" if holder[node] < 0 else f"Agent {holder[node] + 1} at {hdist[node]:.3g} m"
        out.append(RoleCheck(
            f"Agent {agent + 1} takes node {node + 1}",
            f"nearest live agent to node {node + 1} {where}, within {occupancy_radius:g} m",
            who, bool(holder[node] == agent and hdist[node] <= occupancy_radius)))
    for agent, after, within in stays:
        far, _ = excursion(time, pos, agent, after)
        lived = bool(alive[_frame_at(time, after):, agent].all())
        out.append(RoleCheck(
            f"Agent {agent + 1} stays",
            f"alive, within {within:g} m of its position at t = {after:g} s",
            f"moved at most {far:.3g} m" + ("" if lived else ", left the swarm"),
            lived and far <= within))
    d_nodes = _final_agent_node_distances(pos, alive, nodes_t, mask)
    for agent, after, moves in resettles:
        _, final = excursion(time, pos, agent, after)
        nearest = float(d_nodes[agent].min()) if d_nodes.shape[1] else float("inf")
        speed = float(np.linalg.norm(vel[-1, agent]))
        lived = bool(alive[-1, agent])
        out.append(RoleCheck(
            f"Agent {agent + 1} re-settles",
            f"ends > {moves:g} m from its position at t = {after:g} s, farther than "
            f"{occupancy_radius:g} m from every node, slower than {settle_speed:g} m/s",
            f"moved {final:.3g} m, nearest node {nearest:.3g} m, speed {speed:.3g} m/s"
            + ("" if lived else ", left the swarm"),
            lived and final > moves and nearest > occupancy_radius and speed < settle_speed))
    return out
