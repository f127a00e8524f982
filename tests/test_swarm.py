"""quadswarm swarm: shipped scenarios meet their expectations, layout, determinism, bad input."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from quadswarm_cli.config.loader import load, normalized_yaml
from quadswarm_cli.runners.swarm import quad_gains

from .conftest import invoke, run_swarm

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SCENARIOS = ["formation", "tracking", "failure", "lawnmower", "large_swarm", "large_swarm_de",
             "limited_comm", "inline", "inline_assigned"]


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenario_meets_its_expectations(name, tmp_path):
    cfg = load(CONFIGS / f"{name}.yaml")
    assert any(v is not None for v in cfg.expect.model_dump().values()), "no expect: block"
    out = run_swarm(cfg, normalized_yaml(cfg), tmp_path / f"{name}.h5")
    failed = [f"{c.name}: expected {c.expected}, measured {c.measured}"
              for c in out.checks if not c.ok]
    assert not failed, failed
    with h5py.File(tmp_path / f"{name}.h5") as f:
        assert f.attrs["expectations_met"]


def test_failure_sends_the_agent_out_and_the_others_retake_the_node(tmp_path):
    cfg = load(CONFIGS / "failure.yaml")
    out = run_swarm(cfg, normalized_yaml(cfg), tmp_path / "f.h5")
    r = out
    i = cfg.events.failures[0].agent
    t_fail = cfg.events.failures[0].time
    before, after = r.time < t_fail, r.time > t_fail + 1e-9
    assert r.alive[before, i].all() and not r.alive[after, i].any()
    assert r.alive[:, [j for j in range(4) if j != i]].all()
    z = r.position[after, i, 2]
    assert z[-1] < z[0] - 10.0  # sent out in -z
    # before the failure agent i held a node; at the end a survivor holds it
    nodes = r.node_position[0]
    k = int(np.argmin(np.linalg.norm(nodes - r.position[before][-1, i], axis=1)))
    survivors = [j for j in range(4) if j != i]
    d = np.linalg.norm(r.position[-1, survivors] - nodes[k], axis=1)
    assert d.min() < cfg.metrics.occupancy_radius


def test_file_layout_and_same_config_same_file(tmp_path):
    cfg = load(CONFIGS / "inline_assigned.yaml", ["simulation.t_f=5"])
    text = normalized_yaml(cfg)
    run_swarm(cfg, text, tmp_path / "a.h5")
    run_swarm(cfg, text, tmp_path / "b.h5")
    with h5py.File(tmp_path / "a.h5") as a, h5py.File(tmp_path / "b.h5") as b:
        assert a.attrs["kind"] == "swarm" and a.attrs["agent_model"] == "pointmass"
        T = a["time"].shape[0]
        assert T == 5.0 / 0.01 / 5 + 1
        assert a["agents/position"].shape == (T, 5, 3)
        assert a["agents/velocity"].shape == (T, 5, 3)
        assert a["agents/alive"].shape == (T, 5) and a["agents/alive"].dtype == np.int8
        assert a["nodes/position"].shape == (T, 5, 3)
        assert a["metrics/min_distance"].shape == (T,)
        for k in ("min_separation", "collisions", "nodes_occupied", "settle_time", "de"):
            assert k in a["metrics"].attrs
        for name in ("agents/position", "agents/velocity", "nodes/position",
                     "metrics/min_distance", "metrics/centroid_distance"):
            np.testing.assert_array_equal(a[name][...], b[name][...])
        # planar: z never moves
        np.testing.assert_array_equal(a["agents/position"][:, :, 2], 0.0)


def test_moving_nodes_follow_their_expressions(tmp_path):
    cfg = load(CONFIGS / "tracking.yaml", ["simulation.t_f=2", "simulation.dt=0.01",
                                          "output.every=1"])
    out = run_swarm(cfg, normalized_yaml(cfg), tmp_path / "t.h5")
    t = out.time
    np.testing.assert_allclose(out.node_position[:, 0, 0], np.sin(0.5 * t) + 3)
    np.testing.assert_allclose(out.node_position[:, 1, 1], 0.25 * t)


def test_quad_gains_come_from_a_tune_file(runner, tmp_path):
    tune = tmp_path / "tune.yaml"
    tune.write_text("kind: tune\npso: {particles: 3, steps: 2}\nsimulation: {t_f: 0.3}\n")
    res = tmp_path / "tune.h5"
    assert invoke(runner, "tune", tune, "--out", res, "-q").exit_code == 0
    cfg = load(CONFIGS / "formation.yaml", [f"quad.gains_from={res}", "simulation.t_f=0.1"])
    with h5py.File(res) as f:
        np.testing.assert_array_equal(quad_gains(cfg), f["best/gains"][...])
    missing = load(CONFIGS / "formation.yaml", ["quad.gains_from=nothere.h5"])
    r = invoke(runner, "swarm", CONFIGS / "formation.yaml", "--set",
               "quad.gains_from=nothere.h5", "--out", tmp_path / "x.h5")
    assert missing.quad.gains_from == "nothere.h5"
    assert r.exit_code == 2 and "nothere.h5" in r.stderr


def test_unmet_expectation_exits_1(runner, tmp_path):
    out = tmp_path / "i.h5"
    r = invoke(runner, "swarm", CONFIGS / "inline.yaml", "--out", out, "-q",
               "--set", "simulation.t_f=2", "--set", "expect.nodes_occupied=5")
    assert r.exit_code == 1 and "expectations not met" in r.stderr
    assert out.exists()  # the run is complete; only the expectation failed


BAD = [
    ("lemma dl", ["apf.dl=5"], "dl < M/(N-1)"),
    ("lemma cs", ["apf.cs=0.5"], "cs > 1"),
    ("expression", ["nodes.moving=[[\"__import__('os')\", \"0\", \"0\"]]"], "nodes.moving"),
    ("empty waypoints", ["nodes.fixed=[]", "nodes.waypoints=[]"], "waypoints is empty"),
    ("no agents", ["agents.positions=[]"], "N must be >= 1"),
    ("count mismatch", ["agents.count=3"], "agents.count is 3"),
    ("coincident", ["agents.positions=[[1,1,0],[1,1,0],[2,2,0],[3,3,0]]"], "same point"),
    ("failure agent", ["events.failures=[{agent: 7, time: 1}]"], "agent 7"),
    ("bad K", ["control.K=[1,2]"], "control.K"),
]


@pytest.mark.parametrize("label,overrides,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_swarm_config_exits_2(runner, tmp_path, label, overrides, needle):
    args = ["swarm", CONFIGS / "formation.yaml", "--out", tmp_path / "o.h5"]
    for o in overrides:
        args += ["--set", o]
    r = invoke(runner, *args)
    assert r.exit_code == 2, r.output
    msg = " ".join(r.stderr.split())
    assert needle in msg, msg
    assert "formation.yaml" in msg and "Traceback" not in msg
    assert not list(tmp_path.iterdir())


def test_expression_is_refused_not_run(tmp_path, runner):
    marker = tmp_path / "ran"
    expr = f"__import__('pathlib').Path('{marker}').touch()"
    cfg = yaml.safe_load((CONFIGS / "tracking.yaml").read_text())
    cfg["nodes"]["moving"][0][0] = expr
    p = tmp_path / "evil.yaml"
    p.write_text(yaml.safe_dump(cfg))
    r = invoke(runner, "validate", p)
    assert r.exit_code == 2 and not marker.exists()


def test_node_events_add_and_remove_nodes(tmp_path):
    cfg = load(CONFIGS / "inline.yaml", [
        "simulation.t_f=4", "output.every=10",
        "nodes.events=[{time: 1.0, remove: 0}, {time: 2.0, add: [0, 5, 0]}]"])
    out = run_swarm(cfg, normalized_yaml(cfg), tmp_path / "e.h5")
    t, active, nodes = out.time, out.node_active, out.node_position
    assert active.shape[1] == 6
    np.testing.assert_array_equal(active[:, 0], t < 1.0)
    np.testing.assert_array_equal(active[:, 5], t >= 2.0)
    assert active[:, 1:5].all()
    np.testing.assert_array_equal(nodes[:, 5], np.broadcast_to([0, 5, 0], nodes[:, 5].shape))
