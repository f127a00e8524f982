"""``quadswarm swarm``: one APF-SMC swarm run from a config, its metrics, expectations, HDF5."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadswarm_cli.config import budget
from quadswarm_cli.config.experiments import vehicle_of
from quadswarm_cli.config.swarm import SwarmConfig, apf_gains, initial_positions
from quadswarm_cli.errors import ResultFileError
from quadswarm_cli.results.hdf5 import atomic_h5, open_result, write_header
from quadswarm_cli.results.outputs import writes_output
from quadswarm_cli.swarm.expressions import compile_expression
from quadswarm_cli.swarm.metrics import SwarmMetrics, swarm_metrics
from quadswarm_cli.swarm.simulate import NodePlan, SwarmResult, SwarmSetup, simulate_swarm

#: Table 3.1, N = 30, kf = 100: quadcopter agents' SMC gains unless configured.
DEFAULT_QUAD_GAINS = (139.8, 16.09, 18.91, 15.15, 2.84, 2.35, 2.42, 2.20)


@dataclass(frozen=True)
class Check:
    name: str
    expected: str
    measured: str
    ok: bool


@dataclass(frozen=True)
class SwarmOutcome:
    path: Path
    result: SwarmResult
    metrics: SwarmMetrics
    summary: dict[str, float | int]
    checks: list[Check]
    elapsed_s: float

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


def node_plan(cfg: SwarmConfig, n_steps: int) -> NodePlan:
    """Node positions and activity at every step (events applied)."""
    nc = cfg.nodes
    if nc.waypoints is not None:
        return NodePlan(None, None, np.array(nc.waypoints, dtype=float), nc.switch_radius)
    t = np.arange(n_steps + 1) * cfg.simulation.dt
    cols = [np.broadcast_to(np.array(p, dtype=float), (t.size, 3)) for p in nc.fixed]
    for j, exprs in enumerate(nc.moving):
        fns = [compile_expression(e, f"nodes.moving.{j}.{c}") for c, e in enumerate(exprs)]
        cols.append(np.column_stack([np.broadcast_to(f(t), t.shape) for f in fns]))
    active = [np.ones(t.size, dtype=bool) for _ in cols]
    for ev in sorted(nc.events, key=lambda e: e.time):
        if ev.add is not None:
            cols.append(np.broadcast_to(np.array(ev.add, dtype=float), (t.size, 3)))
            active.append(t >= ev.time - 1e-12)
        else:
            active[ev.remove] = active[ev.remove] & (t < ev.time - 1e-12)
    positions = np.stack(cols, axis=1) if cols else np.zeros((t.size, 0, 3))
    act = np.stack(active, axis=1) if active else np.zeros((t.size, 0), dtype=bool)
    return NodePlan(np.ascontiguousarray(positions), np.ascontiguousarray(act))


def quad_gains(cfg: SwarmConfig) -> np.ndarray:
    """(8,) SMC gains: config, a tune result's /best/gains, or Table 3.1 N = 30."""
    q = cfg.quad
    if q.gains is not None:
        return np.array(q.gains.as_tuple())
    if q.gains_from is not None:
        with open_result(q.gains_from, ("tune",)) as f:
            if "best/gains" not in f:
                raise ResultFileError(f"{q.gains_from}: no /best/gains (unfinished run?)")
            return f["best/gains"][...]
    return np.array(DEFAULT_QUAD_GAINS)


def setup_of(cfg: SwarmConfig) -> SwarmSetup:
    """Plain-number setup of a swarm config."""
    sim = cfg.simulation
    n_steps = int(round(sim.t_f / sim.dt))
    n = cfg.agents.n
    plan = node_plan(cfg, n_steps)
    if cfg.assignment == "index":
        assignment = np.arange(n) % plan.m
    elif cfg.assignment is not None:
        assignment = np.array(cfg.assignment, dtype=np.int64)
    else:
        assignment = None
    quad = cfg.agents.model == "quadcopter"
    return SwarmSetup(
        model=cfg.agents.model, x0=initial_positions(cfg.agents), apf=apf_gains(cfg),
        K=np.array(cfg.control.K, dtype=float), phi_b=cfg.control.boundary_layer,
        dt=sim.dt, n_steps=n_steps, nodes=plan, every=cfg.output.every,
        planar=cfg.agents.planar,
        failures=tuple((f.agent, f.time) for f in cfg.events.failures),
        fail_speed=cfg.events.fail_speed, neighbour_radius=cfg.communication_radius,
        assignment=assignment,
        vehicle=vehicle_of(cfg.quad.vehicle) if quad else None,
        gains=np.tile(quad_gains(cfg), (n, 1)) if quad else None,
        attitude_boundary_layer=cfg.quad.boundary_layer if cfg.quad.law == "sat" else 0.0,
        use_rk4=cfg.quad.integrator == "rk4",
    )


def summarize(cfg: SwarmConfig, res: SwarmResult, met: SwarmMetrics) -> dict:
    """The scalar metrics stored as /metrics attributes and checked by ``expect``."""
    final_alive = res.alive[-1]
    speeds = np.linalg.norm(res.velocity[-1][final_alive], axis=1)
    live = res.position[-1][final_alive]
    if live.shape[0] >= 2:
        from scipy.spatial import cKDTree

        nn = cKDTree(live).query(live, k=2)[0][:, 1]
        nn_median = float(np.median(nn))
    else:
        nn_median = 0.0
    nd = met.node_distance
    out: dict[str, float | int] = {
        "min_separation": float(met.closest_distance),
        "min_separation_time": float(met.closest_time),
        "collisions": int(met.collisions),
        "nodes_occupied": int(np.sum(met.occupied)),
        "settle_time": -1.0 if math.isnan(met.settle_time) else float(met.settle_time),
        "settled": bool(not math.isnan(met.settle_time)),
        "final_max_speed": float(speeds.max()) if speeds.size else 0.0,
        "max_final_node_distance": float(np.max(nd)) if nd.size else 0.0,
        "final_centroid_distance": float(met.centroid_offset[-1])
        if met.centroid_offset.size else 0.0,
        "final_nn_median": nn_median,
        "agents_alive": int(final_alive.sum()),
        "diverged": int(res.diverged.sum()),
    }
    if res.waypoint_reached_time is not None:
        out["waypoints_reached"] = int(np.sum(res.waypoint_reached_time >= 0))
        out["waypoints_total"] = int(res.waypoint_reached_time.size)
    return out


def check_expectations(cfg: SwarmConfig, summary: dict) -> list[Check]:
    """Compare ``expect:`` with what was measured."""
    e = cfg.expect
    checks: list[Check] = []

    def add(name: str, expected: str, measured: object, ok: bool) -> None:
        checks.append(Check(name, expected, f"{measured:.4g}" if isinstance(
            measured, float) else str(measured), bool(ok)))

    if e.min_separation_gt is not None:
        add("min_separation", f"> {e.min_separation_gt}", summary["min_separation"],
            summary["min_separation"] > e.min_separation_gt)
    if e.collisions_max is not None:
        add("collisions", f"<= {e.collisions_max}", summary["collisions"],
            summary["collisions"] <= e.collisions_max)
    if e.nodes_occupied is not None:
        add("nodes_occupied", f"= {e.nodes_occupied}", summary["nodes_occupied"],
            summary["nodes_occupied"] == e.nodes_occupied)
    if e.waypoints_reached is not None:
        got = summary.get("waypoints_reached", 0)
        add("waypoints_reached", f"= {e.waypoints_reached}", got, got == e.waypoints_reached)
    if e.max_final_node_distance is not None:
        add("max_final_node_distance", f"<= {e.max_final_node_distance}",
            summary["max_final_node_distance"],
            summary["max_final_node_distance"] <= e.max_final_node_distance)
    if e.final_nn_median_gt is not None:
        add("final_nn_median", f"> {e.final_nn_median_gt}", summary["final_nn_median"],
            summary["final_nn_median"] > e.final_nn_median_gt)
    if e.settled is not None:
        add("settled", str(e.settled), summary["settled"], summary["settled"] == e.settled)
    if e.max_centroid_distance is not None:
        add("final_centroid_distance", f"<= {e.max_centroid_distance}",
            summary["final_centroid_distance"],
            summary["final_centroid_distance"] <= e.max_centroid_distance)
    return checks


@writes_output("out")
def run_swarm(cfg: SwarmConfig, config_yaml: str, out: Path,
              on_progress: Callable[[int, int], None] | None = None) -> SwarmOutcome:
    """Simulate, measure, check and write one swarm run."""
    budget.check(cfg)
    t0 = time.perf_counter()
    setup = setup_of(cfg)
    res = simulate_swarm(setup, on_progress)
    mc = cfg.metrics
    met = swarm_metrics(res.time, res.position, res.velocity, res.alive, res.nodes,
                        collision_radius=mc.collision_radius,
                        occupied_tol=mc.occupancy_radius, speed_threshold=mc.settle_speed,
                        node_mask=res.node_active)
    summary = summarize(cfg, res, met)
    checks = check_expectations(cfg, summary)
    elapsed = time.perf_counter() - t0
    with atomic_h5(out) as f:
        write_header(f, "swarm", config_yaml, elapsed_s=elapsed, agent_model=setup.model,
                     planar=setup.planar, dt=setup.dt, every=setup.every,
                     n_agents=setup.x0.shape[0], n_nodes=setup.nodes.m,
                     expectations_met=all(c.ok for c in checks),
                     thesis_figure=cfg.output.figure or "")
        f.create_dataset("time", data=res.time)
        a = f.create_group("agents")
        for name, data in (("position", res.position), ("velocity", res.velocity),
                           ("alive", res.alive)):
            a.create_dataset(name, data=data, compression="gzip", shuffle=True)
        if res.attitude is not None:
            a.create_dataset("attitude", data=res.attitude, compression="gzip", shuffle=True)
        a.create_dataset("diverged", data=res.diverged)
        nd = f.create_group("nodes")
        nd.create_dataset("position", data=res.nodes, compression="gzip", shuffle=True)
        nd.create_dataset("active", data=res.node_active, compression="gzip", shuffle=True)
        if setup.nodes.waypoints is not None:
            nd.create_dataset("waypoints", data=setup.nodes.waypoints)
            nd.create_dataset("waypoint_reached_time", data=res.waypoint_reached_time)
        ev = f.create_group("events")
        ev.create_dataset("failure_agent", data=np.array([a_ for a_, _ in setup.failures],
                                                         dtype=np.int64))
        ev.create_dataset("failure_time", data=np.array([t_ for _, t_ in setup.failures],
                                                        dtype=float))
        m = f.create_group("metrics")
        for k, v in summary.items():
            m.attrs[k] = v
        g = setup.apf
        m.attrs["de"] = cfg.apf.de
        m.attrs["collision_radius"] = mc.collision_radius
        m.attrs["occupancy_radius"] = mc.occupancy_radius
        m.attrs["final_node_distance"] = met.node_distance
        for k_, v_ in zip(("ka", "ks", "a", "kr", "r", "kl", "cm"), g.as_tuple(), strict=True):
            m.attrs[f"apf_{k_}"] = v_
        m.create_dataset("min_distance", data=met.min_distance)
        m.create_dataset("centroid_distance", data=met.centroid_offset)
        if checks:
            e = f.create_group("expect")
            for c in checks:
                e.attrs[c.name] = f"{'ok' if c.ok else 'FAILED'}: expected {c.expected}, " \
                                  f"measured {c.measured}"
    return SwarmOutcome(out, res, met, summary, checks, elapsed)
