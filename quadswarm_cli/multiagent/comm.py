"""Imperfect communication between agents: packet loss, latency, update period, timeout.

The thesis's agents know every neighbour's position exactly at every step
(within ``communication_radius``). Here each agent ``i`` instead keeps a
record of every other agent ``j``: the last position it received and the step
it received it (docs/model.md section 6, "Communication"):

* **exchanges** happen every ``period`` steps (``k % period == 0``); at an
  exchange each live agent ``j`` sends to each live agent ``i`` within the
  communication radius (true distance at step ``k``) the position it had
  ``latency`` steps earlier, ``x_j(k - latency)`` (``x_j(0)`` before the start);
* **loss** per directed link ``j -> i``, independently per exchange:
  Bernoulli with rate ``rate``, or a two-state Gilbert-Elliott channel per link:
  in state good a packet is lost with ``loss_good``, in state bad with
  ``loss_bad``; after each exchange good -> bad with ``p_good_bad``, bad -> good
  with ``p_bad_good``. Links start in their stationary distribution,
  ``P(bad) = p_good_bad / (p_good_bad + p_bad_good)`` (all good when both are 0),
  so the loss rate is ``(1 - P(bad)) loss_good + P(bad) loss_bad`` from the start
  (:attr:`CommModel.stationary_loss`);
* **records**: a delivered packet replaces ``i``'s record of ``j``; ``i`` feels
  ``j`` (4.8) at the recorded position while the record is at most ``timeout``
  steps old (``timeout = -1``: kept for ever) and ``j`` is alive (a failed agent
  leaves the swarm at once, as with perfect communication), and only if the
  recorded position is within the communication radius of ``i``; before its
  first packet, ``i`` does not know ``j``.

Each agent knows its own position, the nodes and the obstacles exactly.

With no loss, no latency and an exchange every step, every record is the
neighbour's current position: that is today's model, and
:func:`quadswarm_cli.multiagent.simulate.simulate_swarm` then takes the
original code path (:attr:`CommModel.perfect`), bit for bit.

Randomness: one ``numpy.random.Generator`` per run, seeded by the config's
``seed``; per exchange one float32 uniform draw per directed link (two arrays
with Gilbert-Elliott: loss, then transition), in row-major ``(i, j)`` order.
Memory: ``N^2`` records of 9 bytes (the step a packet arrived, the channel
state) and the positions of the last ``latency + timeout + 1`` steps.

:func:`gradient_views_reference` (numpy) and :func:`gradient_views` (numba)
compute ``grad_{x_i} V_i`` from the records and are held equal by a test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numba import prange

from quadswarm_cli.multiagent import apf
from quadswarm_cli.multiagent.apf import APFGains

__all__ = ["CommModel", "LinkState", "gradient_views", "gradient_views_reference"]

BERNOULLI = 0
GILBERT_ELLIOTT = 1
#: first word of the link generator's seed (its draws differ from every other use of a seed)
COMM_SALT = 0x636F6D6D


@dataclass(frozen=True)
class CommModel:
    """Link parameters of a run in steps (see the module docstring).

    ``model``: 0 Bernoulli (``rate``), 1 Gilbert-Elliott (``p_good_bad``,
    ``p_bad_good``, ``loss_good``, ``loss_bad``); ``latency``, ``period``
    (>= 1) and ``timeout`` (-1: never) in steps; ``seed`` of the draws.
    """

    model: int = BERNOULLI
    rate: float = 0.0
    p_good_bad: float = 0.0
    p_bad_good: float = 0.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    latency: int = 0
    period: int = 1
    timeout: int = -1
    seed: int = 0

    @property
    def bad_fraction(self) -> float:
        """Stationary probability of the bad state (0 for Bernoulli)."""
        s = self.p_good_bad + self.p_bad_good
        return 0.0 if self.model == BERNOULLI or s == 0 else self.p_good_bad / s

    @property
    def stationary_loss(self) -> float:
        """Long-run fraction of packets lost."""
        if self.model == BERNOULLI:
            return self.rate
        pb = self.bad_fraction
        return (1.0 - pb) * self.loss_good + pb * self.loss_bad

    @property
    def lossless(self) -> bool:
        """No packet is ever lost."""
        if self.model == BERNOULLI:
            return self.rate == 0.0
        return self.loss_good == 0.0 and (self.loss_bad == 0.0 or self.bad_fraction == 0.0)

    @property
    def perfect(self) -> bool:
        """Every neighbour's current position, every step: the thesis's model."""
        return self.lossless and self.latency == 0 and self.period == 1


def _deliver_py(k, pos, alive, radius2, model, rate, p_gb, p_bg, loss_good, loss_bad,
                u_loss, u_state, bad, heard_at):
    """One exchange at step ``k``: a delivered packet ``j -> i`` sets ``heard_at[i, j] = k``;
    returns (packets sent, packets delivered). Row ``i`` is written by one thread only."""
    n = pos.shape[0]
    sent = 0
    delivered = 0
    for i in prange(n):
        if not alive[i]:
            continue
        for j in range(n):
            if j == i or not alive[j]:
                continue
            if model == GILBERT_ELLIOTT:
                lost = u_loss[i, j] < (loss_bad if bad[i, j] else loss_good)
                if bad[i, j]:
                    bad[i, j] = not (u_state[i, j] < p_bg)
                else:
                    bad[i, j] = u_state[i, j] < p_gb
            else:
                lost = u_loss[i, j] < rate
            d0 = pos[i, 0] - pos[j, 0]
            d1 = pos[i, 1] - pos[j, 1]
            d2 = pos[i, 2] - pos[j, 2]
            if d0 * d0 + d1 * d1 + d2 * d2 > radius2:
                continue
            sent += 1
            if not lost:
                delivered += 1
                heard_at[i, j] = k
    return sent, delivered


_deliver, _deliver_serial = apf._compile_twice(_deliver_py)


class LinkState:
    """Every agent's records of every other agent over one run (module docstring).

    A record is the step ``heard_at[i, j]`` its packet arrived (-1: never); the
    position it carries is ``x_j(max(heard_at - latency, 0))``, kept in the ring
    ``history (H, N, 3)`` of the last ``H = latency + timeout + 1`` steps (every
    step of the run when records never expire), so a link costs 9 bytes, not a
    copied position. ``bad (N, N)``: the Gilbert-Elliott state of each link;
    ``sent``, ``delivered``: packet counts. ``n_steps``: the run's length.
    """

    def __init__(self, model: CommModel, x0: np.ndarray, n_steps: int | None = None):
        n = x0.shape[0]
        self.model = model
        self.rng = np.random.default_rng([COMM_SALT, model.seed])
        self.heard_at = np.full((n, n), -1, dtype=np.int64)
        if model.timeout >= 0:
            slots = model.latency + model.timeout + 1
        elif n_steps is None:
            raise ValueError("records that never expire need the run's n_steps")
        else:
            slots = n_steps + model.latency + 1
        self.history = np.repeat(np.asarray(x0, dtype=np.float64)[None], slots, 0)
        if model.model == GILBERT_ELLIOTT:
            self.bad = self.rng.random((n, n)) < model.bad_fraction
        else:
            self.bad = np.zeros((n, n), dtype=bool)
        self.sent = 0
        self.delivered = 0

    def exchange(self, k: int, pos: np.ndarray, alive: np.ndarray,
                 radius: float | None) -> None:
        """Step ``k`` with true positions ``pos (N, 3)``: remember them, and exchange
        packets if ``k`` is an exchange step."""
        m = self.model
        self.history[k % self.history.shape[0]] = pos
        if k % m.period:
            return
        n = pos.shape[0]
        u_loss = self.rng.random((n, n), dtype=np.float32)
        u_state = self.rng.random((n, n), dtype=np.float32) if m.model == GILBERT_ELLIOTT \
            else u_loss
        radius2 = math.inf if radius is None else float(radius) ** 2
        kernel = _deliver_serial if _serial(n) else _deliver
        sent, delivered = kernel(k, np.ascontiguousarray(pos), alive, radius2, m.model,
                                 m.rate, m.p_good_bad, m.p_bad_good, m.loss_good, m.loss_bad,
                                 u_loss, u_state, self.bad, self.heard_at)
        self.sent += sent
        self.delivered += delivered

    @property
    def known(self) -> np.ndarray:
        """(N, N, 3) m: ``known[i, j]``, the position ``i``'s record of ``j`` carries
        (meaningless where ``heard_at`` is -1)."""
        n = self.heard_at.shape[0]
        src = np.maximum(self.heard_at - self.model.latency, 0) % self.history.shape[0]
        return self.history[src, np.arange(n)[None, :]]

    def heard(self, k: int, alive: np.ndarray) -> np.ndarray:
        """(N, N) bool: at step ``k`` agent ``i`` holds a live record of ``j``."""
        h = self.heard_at
        ok = (h >= 0) & alive[None, :] & alive[:, None]
        if self.model.timeout >= 0:
            ok &= k - h <= self.model.timeout
        np.fill_diagonal(ok, False)
        return ok

    def gradient(self, k: int, x: np.ndarray, nodes: np.ndarray, g: APFGains,
                 node_mask: np.ndarray | None, radius: float | None, alive: np.ndarray,
                 assignment: np.ndarray | None) -> np.ndarray:
        """``grad_{x_i} V_i`` (4.6) at step ``k`` from the records (:func:`gradient_views`)."""
        m = self.model
        return gradient_views(x, self.history, self.heard_at, k, m.timeout, m.latency, nodes,
                              g, node_mask, radius, alive, assignment)

    def scalars(self) -> dict[str, float | int]:
        """Packet counts of the run and the measured loss fraction."""
        return {"packets_sent": int(self.sent), "packets_delivered": int(self.delivered),
                "link_loss_measured": 1.0 - self.delivered / self.sent if self.sent else 0.0}


def _serial(n: int) -> bool:
    """Take the serial kernels (a parallel launch costs more than N^2 small work)."""
    return n * n <= apf.SERIAL_MAX_WORK or numba.get_num_threads() == 1


def gradient_views_reference(x: np.ndarray, known: np.ndarray, heard: np.ndarray,
                             nodes: np.ndarray, g: APFGains, node_mask=None,
                             neighbour_radius: float | None = None, alive=None,
                             assignment=None) -> np.ndarray:
    """``grad_{x_i} V_i`` with neighbour ``j`` seen at ``known[i, j]`` and felt only where
    ``heard (N, N)``, plain numpy (the definition).

    The node part is :func:`~quadswarm_cli.multiagent.apf.gradient_reference`'s; the
    neighbour part ``- sum_j fr(|x_i - y_ij|) (x_i - y_ij)`` over the heard ``j``
    whose record ``y_ij`` is within the radius of ``x_i``. Returns ``(N, 3)`` PU/m.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    alive = np.ones(n, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
    grad = apf.node_gradient_reference(x, nodes, g, node_mask, alive, assignment)
    diff = x[:, None, :] - known
    d2 = np.sum(diff * diff, axis=-1)
    r2 = math.inf if neighbour_radius is None else float(neighbour_radius) ** 2
    w = heard & alive[:, None] & alive[None, :] & ~np.eye(n, dtype=bool) & (d2 <= r2)
    frp = np.where(w, apf._fr_d2(d2, g.kr, g.r, g.kl, g.cm), 0.0)
    return grad - np.sum(frp[:, :, None] * diff, axis=1)


def _grad_views_py(x, history, heard_at, k, timeout, latency, alive, radius2, kr, r, kl, cm,
                   cut_r, out):
    """Subtract each agent's heard neighbours' (4.8) forces, at their records, from ``out``."""
    n = x.shape[0]
    slots = history.shape[0]
    for i in prange(n):
        if not alive[i]:
            continue
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for j in range(n):
            h = heard_at[i, j]
            if j == i or h < 0 or not alive[j] or (timeout >= 0 and k - h > timeout):
                continue
            s = max(h - latency, 0) % slots
            d0 = x[i, 0] - history[s, j, 0]
            d1 = x[i, 1] - history[s, j, 1]
            d2 = x[i, 2] - history[s, j, 2]
            q = d0 * d0 + d1 * d1 + d2 * d2
            if q > radius2:
                continue
            f = apf._fr_nb(q, kr, r, kl, cm, cut_r)
            g0 += f * d0
            g1 += f * d1
            g2 += f * d2
        out[i, 0] -= g0
        out[i, 1] -= g1
        out[i, 2] -= g2


_grad_views, _grad_views_serial = apf._compile_twice(_grad_views_py)


def gradient_views(x: np.ndarray, history: np.ndarray, heard_at: np.ndarray, k: int,
                   timeout: int, latency: int, nodes: np.ndarray, g: APFGains,
                   node_mask=None, neighbour_radius: float | None = None, alive=None,
                   assignment=None) -> np.ndarray:
    """:func:`gradient_views_reference` compiled, with the records given as in
    :class:`LinkState`: ``heard_at (N, N)`` (step of the record, -1: none) into the ring
    ``history (H, N, 3)``, at step ``k``, with ``timeout`` (steps, -1: never) and
    ``latency`` (steps). O(N^2), parallel over agents."""
    x, nodes, node_mask, radius2, alive, assignment = apf._prepare(
        x, nodes, node_mask, neighbour_radius, alive, assignment)
    out = apf.node_gradient(x, nodes, g, node_mask, alive, assignment)
    n = x.shape[0]
    cut_r = apf._gauss_cut(2.0 * g.kr / g.r, g.r)
    kernel = _grad_views_serial if _serial(n) else _grad_views
    kernel(x, np.ascontiguousarray(history, dtype=np.float64), heard_at, int(k), int(timeout),
           int(latency), alive, radius2, g.kr, g.r, g.kl, g.cm, cut_r, out)
    return out
