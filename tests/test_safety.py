"""Swarm safety and performance metrics: values on constructed cases, and in runs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import quadswarm_cli as qs
from quadswarm_cli.multiagent import metrics, safety

from .conftest import invoke


def _brute_clearance(p: np.ndarray, r_h: float, r_v: float) -> float:
    best = np.inf
    for i, j in itertools.combinations(range(len(p)), 2):
        d = p[i] - p[j]
        best = min(best, np.sqrt((d[0] ** 2 + d[1] ** 2) / (2 * r_h) ** 2
                                 + d[2] ** 2 / (2 * r_v) ** 2))
    return best


def test_ellipsoid_clearance_is_one_when_the_ellipsoids_touch():
    r_h, r_v = 0.12, 0.3
    side = np.array([[[0, 0, 0], [2 * r_h, 0, 0]]], dtype=float)
    above = np.array([[[0, 0, 0], [0, 0, 2 * r_v]]], dtype=float)
    alive = np.ones((1, 2), dtype=bool)
    assert safety.ellipsoid_clearance(side, alive, r_h, r_v)[0] == pytest.approx(1.0)
    assert safety.ellipsoid_clearance(above, alive, r_h, r_v)[0] == pytest.approx(1.0)
    # 0.5 m straight above another is inside its downwash ellipsoid: < 1
    below = np.array([[[0, 0, 0], [0, 0, 0.5]]], dtype=float)
    assert safety.ellipsoid_clearance(below, alive, r_h, r_v)[0] < 1.0
    alone = np.array([[True, False]])
    assert safety.ellipsoid_clearance(side, alone, r_h, r_v)[0] == np.inf


def test_ellipsoid_clearance_equals_the_brute_force_minimum():
    rng = np.random.default_rng(3)
    pos = rng.uniform(-2, 2, (5, 30, 3))
    alive = rng.random((5, 30)) > 0.2
    got = safety.ellipsoid_clearance(pos, alive, 0.12, 0.3)
    for k in range(5):
        assert got[k] == pytest.approx(_brute_clearance(pos[k, alive[k]], 0.12, 0.3),
                                       rel=1e-12)


def _line(n: int) -> np.ndarray:
    return np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])


@pytest.mark.parametrize("n", [5, 40, 400])  # 400: the sparse shift-invert solver
def test_lambda2_of_a_path_complete_graph_and_two_components(n):
    path = _line(n)
    lam = safety.algebraic_connectivity(path[None], np.ones((1, n), bool), 1.5, np.array([0]))
    assert lam[0] == pytest.approx(2 * (1 - np.cos(np.pi / n)), rel=1e-6)
    complete = safety.algebraic_connectivity(path[None], np.ones((1, n), bool), 2.0 * n,
                                             np.array([0]))
    assert complete[0] == pytest.approx(n, rel=1e-9)
    assert safety.algebraic_connectivity(path[None], np.ones((1, n), bool), None,
                                         np.array([0]))[0] == n
    split = path.copy()
    split[n // 2:, 0] += 10.0
    two = safety.algebraic_connectivity(split[None], np.ones((1, n), bool), 1.5, np.array([0]))
    assert two[0] == pytest.approx(0.0, abs=1e-9)


def test_formation_error_and_reform_time_on_a_constructed_run():
    time = np.arange(6.0)
    node_d = np.array([[0.1, 0.3], [0.1, 2.0], [0.1, 1.0], [0.1, 0.2], [0.1, 0.2],
                       [0.1, np.nan]])
    fe = safety.formation_error(node_d)
    np.testing.assert_allclose(fe, [0.2, 1.05, 0.55, 0.15, 0.15, 0.1])
    vel = np.zeros((6, 3, 3))
    vel[3, 0, 0] = 1.0  # still moving at t = 3 s: re-formed for good from t = 4 s
    alive = np.ones((6, 3), bool)
    # t = 1: node 2 at 2.0 m; t = 2: 1.0 m; t = 3: held but agent 0 moving; t = 4 on: ok
    assert safety.reform_time(time, vel, alive, node_d, 1.0, 0.5, 0.05) == 3.0
    assert safety.reform_time(time, vel, alive, node_d + 5, 1.0, 0.5, 0.05) == -1.0
    calm = np.zeros((6, 3, 3))
    assert safety.reform_time(time, calm, alive, np.full((6, 2), 0.1), 2.0, 0.5, 0.05) == 0.0


def test_stuck_agent_detector_fires_on_a_lonely_rest_far_from_the_nodes():
    time = np.arange(0.0, 20.0, 0.5)
    n_t = time.size
    pos = np.zeros((n_t, 4, 3))
    pos[:, 0] = [20.0, 0, 0]  # alone, far from the node, at rest: stuck
    pos[:, 1] = [0.2, 0, 0]  # at the node: not stuck
    pos[:, 2] = [-20.0, 0, 0]  # with agent 3 beside it: an aggregate, not stuck
    pos[:, 3] = [-21.0, 0, 0]
    vel = np.zeros_like(pos)
    vel[: n_t // 2, 0, 0] = 1.0  # agent 0 comes to rest at t = 10 s
    nodes = np.zeros((n_t, 1, 3))
    mask = np.ones((n_t, 1), bool)
    alive = np.ones((n_t, 4), bool)
    since = safety.stuck_agents(time, vel, alive, safety.agent_node_distance(pos, nodes, mask),
                                safety.neighbour_distance(pos, alive), speed=0.05, hold=5.0,
                                distance=4.0)
    np.testing.assert_array_equal(since, [10.0, -1.0, -1.0, -1.0])
    short = safety.stuck_agents(time, vel, alive, safety.agent_node_distance(pos, nodes, mask),
                                safety.neighbour_distance(pos, alive), speed=0.05, hold=15.0,
                                distance=4.0)
    assert (short == -1).all()  # rested for 10 s only


@pytest.mark.parametrize(("n", "m"), [(1, 1), (2, 3), (4, 4), (17, 5), (64, 64)])
def test_many_frames_at_once_equal_a_kd_tree_per_frame(monkeypatch, n, m):
    """Small swarms take the all-pairs path over blocks of frames: the same bits as the
    k-d tree per frame, dead agents and inactive nodes included; blocks cut mid-run."""
    rng = np.random.default_rng(n)
    T = 700
    pos = rng.normal(size=(T, n, 3)) * 3
    alive = rng.random((T, n)) > 0.2
    nodes, mask = rng.normal(size=(T, m, 3)), rng.random((T, m)) > 0.3

    def measured():
        return (safety.neighbour_distance(pos, alive),
                safety.ellipsoid_clearance(pos, alive, 0.12, 0.3),
                safety.agent_node_distance(pos, nodes, mask))

    monkeypatch.setattr(metrics, "_BUDGET", 1000)
    fast = measured()
    monkeypatch.setattr(metrics, "DENSE_MAX_AGENTS", 0)
    for got, want in zip(fast, measured(), strict=True):
        np.testing.assert_array_equal(got, want)
    assert np.isinf(fast[0][~alive]).all() and (n < 2 or np.isfinite(fast[0]).any())


def test_a_settled_formation_is_safe_connected_and_nobody_is_stuck(tmp_path):
    r = qs.swarm(qs.load_config("formation"))
    m = r.metrics
    assert r.ok and m["stuck_agents"] == 0
    assert m["ellipsoid_clearance"] > 1.0 and m["ellipsoid_violations"] == 0
    assert m["lambda2_min"] == pytest.approx(4.0)  # no radius: the complete graph K4
    assert m["formation_error"] < m["occupancy_radius"]
    assert r.ellipsoid_clearance.shape == r.time.shape == r.formation_error.shape
    back = qs.open_result(r.save(tmp_path / "f.h5"))
    np.testing.assert_array_equal(back.connectivity, r.connectivity)
    np.testing.assert_array_equal(back.stuck_since, r.stuck_since)


def test_failure_run_reports_its_reform_time():
    r = qs.swarm(qs.load_config("failure"))
    t_fail = float(r.failure_time[0])
    assert 0 < r.metrics["reform_time"] < r.time[-1] - t_fail


def test_safety_expectations_are_checked_and_bad_settings_exit_2(runner, tmp_path):
    r = invoke(runner, "swarm", "limited_comm", "--set", "expect={lambda2_min_gt: 0.0, "
               "stuck_agents_max: 0}", "--out", tmp_path / "l.h5", "--json")
    import json

    doc = json.loads(r.stdout)
    checks = {c["name"]: c for c in doc["expectations"]}
    assert checks["stuck_agents"]["ok"]
    assert checks["lambda2_min"]["ok"] == (doc["metrics"]["lambda2_min"] > 0)
    assert r.exit_code == (0 if all(c["ok"] for c in checks.values()) else 1)
    bad = invoke(runner, "swarm", "formation", "--set", "metrics.ellipsoid=[0.1, -1]")
    assert bad.exit_code == 2 and "metrics.ellipsoid" in bad.stderr
