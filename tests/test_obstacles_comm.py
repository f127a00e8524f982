"""Obstacles in the APF and the imperfect communication model (issue 16, parts 1-2)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest

import quadswarm_cli as qs
from quadswarm_cli.config.loader import load
from quadswarm_cli.multiagent import obstacles as obst
from quadswarm_cli.multiagent.apf import APFGains, gradient, lemma_gains, single_agent_gains
from quadswarm_cli.multiagent.comm import (
    BERNOULLI,
    GILBERT_ELLIOTT,
    INITIAL,
    LOSS,
    TRANSITION,
    CommModel,
    LinkState,
    draw_key,
    gradient_views,
    gradient_views_reference,
    link_uniforms,
)
from quadswarm_cli.multiagent.simulate import NodePlan, SwarmSetup, simulate_swarm
from quadswarm_cli.runners.swarm import swarm_setup_of

from .conftest import invoke

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SHIPPED = ["formation", "tracking", "failure", "lawnmower", "large_swarm", "large_swarm_de",
           "limited_comm", "inline", "inline_assigned"]


def _field(rng: np.random.Generator) -> obst.Obstacles:
    return obst.Obstacles.of([
        ("sphere", (0.0, 0.0, 0.0), 1.0, 2.0, 1.5),
        ("cylinder", (3.0, -1.0), 0.5, 1.0, 2.0),
        ("sphere", tuple(rng.uniform(-3, 3, 3)), 0.0, 0.5, 1.0),  # a point obstacle
    ])


# ----------------------------------------------------------------------------- obstacles


def test_obstacle_kernel_equals_the_reference_and_the_potentials_gradient():
    rng = np.random.default_rng(3)
    obs = _field(rng)
    x = rng.uniform(-4, 5, (400, 3))
    alive = rng.random(400) > 0.1
    ref = obst.gradient_reference(x, obs, alive)
    got = obst.gradient(x, obs, alive, np.zeros((400, 3)))
    assert np.max(np.abs(got - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))
    rho = obst.clearance(x, obs)
    # every case occurs: inside an obstacle, within rho0, beyond every rho0
    assert (rho < 0).any() and ((rho > 0) & (rho < obs.rho0)).any()
    assert (np.all(rho >= obs.rho0, axis=1)).any()
    beyond = np.all(rho >= obs.rho0, axis=1)
    assert not ref[beyond].any() and not ref[~alive].any()
    # outside the obstacles (past the clamp) the gradient is the potential's
    ok = np.all(rho > 0.05, axis=1) & alive
    h = 1e-6
    fd = np.stack([(obst.potential(x[ok] + h * e, obs) - obst.potential(x[ok] - h * e, obs))
                   / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(ref[ok], fd, rtol=1e-5, atol=1e-6)
    # the force (-grad U) pushes away from the surface: grad U . grad rho < 0 within rho0
    sphere = obst.Obstacles.of([("sphere", (0.0, 0.0, 0.0), 1.0, 1.0, 2.0)])
    p = np.array([[1.5, 0.0, 0.0], [0.0, -2.5, 0.0]])
    gs = obst.gradient_reference(p, sphere)
    assert gs[0, 0] < 0 and gs[1, 1] > 0
    # a cylinder is blind to z
    cyl = obst.Obstacles.of([("cylinder", (0.0, 0.0), 1.0, 1.0, 2.0)])
    q = np.array([[1.5, 0.0, -7.0], [1.5, 0.0, 30.0]])
    gq = obst.gradient_reference(q, cyl)
    assert gq[0, 2] == 0 and np.array_equal(gq[0], gq[1])


def _one_agent(x0, node, obstacles, n_steps, dt=0.01, comm=None, every=1):
    g = single_agent_gains(ka=1.0, cm=0.5)
    node = np.asarray(node, dtype=float).reshape(1, 3)
    plan = NodePlan(np.broadcast_to(node, (n_steps + 1, 1, 3)), np.ones((n_steps + 1, 1), bool))
    setup = SwarmSetup(model="pointmass", x0=np.array([x0], dtype=float), apf=g,
                       K=np.array([2.0, 2.0, 2.0]), phi_b=0.5, dt=dt, n_steps=n_steps,
                       nodes=plan, every=every, obstacles=obstacles, comm=comm)
    return simulate_swarm(setup)


def test_an_agent_flying_head_on_at_a_sphere_stops_outside_it():
    """The node is behind the sphere, on the line of flight: the agent is held in front
    of the sphere (the APF's local minimum), at rest, never inside."""
    sphere = obst.Obstacles.of([("sphere", (0.0, 0.0, 0.0), 1.0, 2.0, 2.0)])
    r = _one_agent([-10.0, 0.0, 0.0], [10.0, 0.0, 0.0], sphere, 3000)
    rho = obst.clearance(r.position[:, 0], sphere)[:, 0]
    assert rho.min() > 0.3
    x_end = r.position[-1, 0]
    assert -3.0 < x_end[0] < -1.0 and np.allclose(x_end[1:], 0.0)
    assert np.linalg.norm(r.velocity[-1, 0]) < 1e-3
    # at rest where attraction and repulsion balance (ka = 1, cm = 0.5, eta = rho0 = 2):
    # ka d / sqrt(d^2 + cm^2) = eta (1/rho - 1/rho0) / rho^2
    d, rho_end = 10.0 - x_end[0], rho[-1]
    assert math.isclose(d / math.hypot(d, 0.5), 2.0 * (1 / rho_end - 0.5) / rho_end**2,
                        rel_tol=1e-3)
    # without the sphere's repulsion the same flight goes straight through it
    free = _one_agent([-10.0, 0.0, 0.0], [10.0, 0.0, 0.0],
                      replace(sphere, eta=np.zeros(1)), 3000)
    assert obst.clearance(free.position[:, 0], sphere).min() < -0.9


def test_obstacle_metrics_count_contacts_once():
    cyl = obst.Obstacles.of([("cylinder", (0.0, 0.0), 1.0, 1.0, 2.0)])
    x = np.array([3.0, 1.1, 1.05, 1.1, 3.0, 0.5, 0.5])  # in contact twice (margin 0.15)
    pos = np.zeros((x.size, 2, 3))
    pos[:, 0, 0] = x
    pos[:, 1, 0] = 10.0
    alive = np.ones((x.size, 2), dtype=bool)
    assert obst.collision_events(pos, alive, cyl, 0.15) == 2
    np.testing.assert_allclose(obst.clearance_series(pos, alive, cyl), x - 1.0)
    alive[5:, 0] = False  # a dead agent hits nothing
    assert obst.collision_events(pos, alive, cyl, 0.15) == 1


# ----------------------------------------------------------------------------- communication


@pytest.mark.parametrize("name", SHIPPED)
def test_perfect_links_are_todays_code_path_bit_for_bit(name):
    """Defaults, and an explicit zero loss / zero latency / every-step model with any seed,
    run the original path (no link records) and give its trajectories bit for bit."""
    short = ["simulation.t_f=3", "expect={}"]
    if name == "failure":
        short.append("events.failures=[{agent: 0, time: 1.5}]")
    cfg = load(CONFIGS / f"{name}.yaml", short)
    setup = swarm_setup_of(cfg)
    assert setup.comm.perfect
    before = simulate_swarm(replace(setup, comm=None))  # the code path without the model
    explicit = load(CONFIGS / f"{name}.yaml", [*short, "seed=12345", "communication.latency=0",
                                               "communication.loss={model: bernoulli, rate: 0}",
                                               f"communication.period={cfg.simulation.dt}",
                                               "communication.timeout=0.5"])
    for c in (cfg, explicit):
        run = simulate_swarm(swarm_setup_of(c))
        assert run.links is None
        assert np.array_equal(run.position, before.position)
        assert np.array_equal(run.velocity, before.velocity)


def _swarm_setup(name: str, *sets: str) -> SwarmSetup:
    return swarm_setup_of(load(CONFIGS / f"{name}.yaml", list(sets)))


@pytest.mark.parametrize("name", ["failure", "large_swarm"])
def test_link_records_without_loss_give_the_perfect_run(name):
    """A channel that is lossy only on paper (P(good -> bad) = 1e-300) takes the record
    path; it delivers every packet and equals the perfect run to rounding."""
    setup = _swarm_setup(name, "simulation.t_f=3", "expect={}")
    nearly = replace(setup.comm, model=GILBERT_ELLIOTT, p_good_bad=1e-300, p_bad_good=1.0)
    assert not nearly.perfect
    perfect = simulate_swarm(setup)
    records = simulate_swarm(replace(setup, comm=nearly))
    assert records.links["packets_delivered"] == records.links["packets_sent"] > 0
    np.testing.assert_allclose(records.position, perfect.position, rtol=0, atol=1e-9)


def test_with_loss_rate_one_agents_feel_no_neighbours():
    setup = _swarm_setup("large_swarm", "simulation.t_f=5")
    g = setup.apf
    deaf = simulate_swarm(replace(setup, comm=replace(setup.comm, rate=1.0)))
    assert deaf.links["packets_delivered"] == 0 and deaf.links["packets_sent"] > 0
    alone = simulate_swarm(replace(setup, apf=APFGains(**{**g.__dict__, "kr": 0.0, "kl": 0.0})))
    np.testing.assert_allclose(deaf.position, alone.position, rtol=0, atol=1e-12)
    together = simulate_swarm(setup)
    assert np.max(np.abs(together.position - alone.position)) > 0.1


def test_latency_k_delays_what_an_agent_sees_by_exactly_k_steps():
    n, k_lat, steps = 5, 7, 40
    traj = np.random.default_rng(1).normal(size=(steps, n, 3)).cumsum(axis=0)
    alive = np.ones(n, dtype=bool)
    links = LinkState(CommModel(latency=k_lat, timeout=-1), traj[0], steps)
    for k in range(steps):
        links.exchange(k, traj[k], alive, None)
        seen = traj[max(k - k_lat, 0)]
        for i in range(n):
            others = [j for j in range(n) if j != i]
            assert np.array_equal(links.known[i, others], seen[others])
        assert (links.heard_at[~np.eye(n, dtype=bool)] == k).all()


def test_update_period_and_timeout():
    n, period, timeout = 4, 5, 3
    traj = np.arange(30 * n * 3, dtype=float).reshape(30, n, 3)
    alive = np.ones(n, dtype=bool)
    links = LinkState(CommModel(period=period, timeout=timeout), traj[0])
    off = ~np.eye(n, dtype=bool)
    for k in range(30):
        links.exchange(k, traj[k], alive, None)
        last = k - k % period
        fresh = k - last <= timeout
        assert links.heard(k, alive)[off].all() == fresh
        assert not fresh or np.array_equal(links.known[0, 1], traj[last, 1])
    # a neighbour out of range is not heard from; its record ages out
    far = traj[0].copy()
    far[3] += 100.0
    links = LinkState(CommModel(timeout=timeout), far)
    for k in range(timeout + 2):
        links.exchange(k, far, alive, 10.0)
    assert not links.heard(timeout + 1, alive)[:, 3].any()
    assert links.heard(timeout + 1, alive)[0, 1]


def test_gilbert_elliott_long_run_loss_is_the_stationary_value():
    """1e4 links x 1000 exchanges: the measured loss fraction is within 0.005 of
    (1 - pi_b) loss_good + pi_b loss_bad (its standard deviation here is about 4e-4:
    the bursts correlate a link's packets over 1 / (p_gb + p_bg) = 4 exchanges), and
    losses come in bursts: a loss follows a loss far more often than on average."""
    m = CommModel(model=GILBERT_ELLIOTT, p_good_bad=0.05, p_bad_good=0.2, loss_good=0.02,
                  loss_bad=0.9, seed=4)
    assert math.isclose(m.stationary_loss, 0.8 * 0.02 + 0.2 * 0.9)
    n = 100
    x = np.zeros((n, 3))
    x[:, 0] = np.arange(n)
    alive = np.ones(n, dtype=bool)
    links = LinkState(m, x, 1000)
    off = ~np.eye(n, dtype=bool)
    lost_before = np.zeros((n, n), dtype=bool)
    pairs = repeats = 0
    for k in range(1000):
        links.exchange(k, x, alive, None)
        lost = (links.heard_at != k) & off
        if k:
            pairs += int(lost_before.sum())
            repeats += int((lost & lost_before).sum())
        lost_before = lost
    measured = 1.0 - links.delivered / links.sent
    assert links.sent == 1000 * n * (n - 1)
    assert abs(measured - m.stationary_loss) < 0.005, measured
    # P(loss | loss before) for this chain: sum_s P(s | lost) P(lost next | s)
    pb = m.bad_fraction
    lost_bad = pb * m.loss_bad / m.stationary_loss
    p_next_bad = {True: 1 - m.p_bad_good, False: m.p_good_bad}
    cond = sum(w * (p_next_bad[s] * m.loss_bad + (1 - p_next_bad[s]) * m.loss_good)
               for s, w in ((True, lost_bad), (False, 1 - lost_bad)))
    assert abs(repeats / pairs - cond) < 0.01 and cond > 3 * m.stationary_loss
    bern = LinkState(CommModel(model=BERNOULLI, rate=0.188, seed=4), x, 200)
    for k in range(200):
        bern.exchange(k, x, alive, None)
    assert abs(1.0 - bern.delivered / bern.sent - 0.188) < 0.005


@pytest.mark.parametrize("n", [30, 400])  # the serial and the parallel kernel
def test_link_draws_are_the_documented_hash(n):
    """Deliveries and Gilbert-Elliott states follow link_uniforms (the numpy definition
    of the counter-based draws) exactly: a packet j -> i is lost iff its loss uniform
    is below the loss probability of the link's state, and the state steps on by its
    transition uniform; out-of-range links send nothing but their state steps on."""
    rng = np.random.default_rng(6)
    x = np.c_[rng.uniform(-10, 10, (n, 2)), np.zeros(n)]
    alive = rng.random(n) > 0.1
    m = CommModel(model=GILBERT_ELLIOTT, p_good_bad=0.3, p_bad_good=0.4, loss_good=0.1,
                  loss_bad=0.8, seed=17)
    links = LinkState(m, x, 10)
    bad = link_uniforms(draw_key(17, 0, INITIAL), n) < m.bad_fraction
    assert np.array_equal(links.bad, bad) and 0 < bad.mean() < 1
    pair = alive[:, None] & alive[None, :] & ~np.eye(n, dtype=bool)
    in_range = np.sum((x[:, None] - x[None]) ** 2, axis=-1) <= 8.0**2
    for k in range(3):
        links.exchange(k, x, alive, 8.0)
        u = link_uniforms(draw_key(17, k, LOSS), n)
        v = link_uniforms(draw_key(17, k, TRANSITION), n)
        delivered = pair & in_range & (u >= np.where(bad, m.loss_bad, m.loss_good))
        assert np.array_equal(links.heard_at == k, delivered)
        bad = np.where(pair, np.where(bad, v >= m.p_bad_good, v < m.p_good_bad), bad)
        assert np.array_equal(links.bad, bad)
    # the draws are uniform: a Bernoulli run's loss fraction (4 sigma = 0.001)
    bern = LinkState(CommModel(rate=0.3, seed=5), x, 10)
    for k in range(10):
        bern.exchange(k, x, alive, None)
    assert abs(1 - bern.delivered / bern.sent - 0.3) < 0.001 + 4 * 0.46 / math.sqrt(bern.sent)


def test_a_fused_step_is_an_exchange_then_the_record_gradient():
    """LinkState.step (exchange and forces in one kernel pass, what runs use) gives the
    records and the gradient of exchange() followed by gradient(), bit for bit."""
    rng = np.random.default_rng(12)
    n, m = 300, 2
    g = lemma_gains(n, m, 2.0, ka=1.0, cm=1.0, cs=10.0, dl=0.001, ds=0.001)
    model = CommModel(rate=0.3, latency=3, period=2, timeout=5, seed=3)
    x = rng.uniform(-20, 20, (n, 3))
    nodes = rng.uniform(-5, 5, (m, 3))
    alive = rng.random(n) > 0.05
    fused, split = LinkState(model, x), LinkState(model, x)
    for k in range(12):
        x = x + rng.normal(0, 0.05, x.shape)
        got = fused.step(k, x, nodes, g, None, 15.0, alive, None)
        split.exchange(k, x, alive, 15.0)
        ref = split.gradient(k, x, nodes, g, None, 15.0, alive, None)
        assert np.array_equal(got, ref) and np.array_equal(fused.heard_at, split.heard_at)
    assert fused.sent == split.sent > 0 and fused.delivered == split.delivered > 0
    known = fused.known
    np.testing.assert_allclose(got, gradient_views_reference(
        x, known, fused.heard(11, alive), nodes, g, None, 15.0, alive), rtol=0, atol=1e-9)


def test_record_gradient_kernel_equals_the_reference():
    rng = np.random.default_rng(9)
    n, m = 80, 3
    g = lemma_gains(n, m, 2.0, ka=1.0, cm=0.5, cs=10.0, dl=0.01, ds=0.01)
    x = np.c_[rng.uniform(-8, 8, (n, 2)), rng.uniform(-1, 1, n)]
    latency, slots = 3, 14
    history = x[None, :, :] + rng.normal(0, 0.3, (slots, n, 3))
    heard_at = rng.integers(-1, 20, (n, n))
    k, timeout = 20, 10
    heard = (heard_at >= 0) & (k - heard_at <= timeout)
    known = history[np.maximum(heard_at - latency, 0) % slots, np.arange(n)[None, :]]
    nodes = rng.uniform(-5, 5, (m, 3))
    alive = rng.random(n) > 0.1
    for radius in (None, 4.0):
        ref = gradient_views_reference(x, known, heard, nodes, g, None, radius, alive)
        got = gradient_views(x, history, heard_at, k, timeout, latency, nodes, g, None, radius,
                             alive)
        assert np.max(np.abs(got - ref)) <= 1e-9 and np.max(np.abs(ref)) > 0.5
    # records equal to the true positions, all fresh: the thesis's gradient
    exact = gradient_views(x, x[None], np.zeros((n, n), np.int64), 0, -1, 0, nodes, g, None,
                           4.0, alive)
    np.testing.assert_allclose(exact, gradient(x, nodes, g, None, 4.0, alive), atol=1e-9)
    # records the ring does not hold (from after k, or older than its slots) are refused,
    # not read out of bounds
    for bad_k, bad_timeout in ((5, 10), (40, -1)):
        with pytest.raises(ValueError, match="do not hold"):
            gradient_views(x, history, heard_at, bad_k, bad_timeout, latency, nodes, g)


def test_link_parameters_and_seed_are_recorded_and_the_seed_matters(tmp_path):
    sets = ["simulation.t_f=4", "communication.loss={model: gilbert_elliott, p_good_bad: 0.1, "
            "p_bad_good: 0.3}", "communication.latency=0.05", "communication.period=0.02"]
    a = qs.swarm(qs.load_config("large_swarm", set=[*sets, "seed=3"]))
    path = a.save(tmp_path / "a.h5")
    again = qs.swarm(qs.load_config("large_swarm", set=[*sets, "seed=3"]))
    other = qs.swarm(qs.load_config("large_swarm", set=[*sets, "seed=4"]))
    assert np.array_equal(a.position, again.position)
    assert not np.array_equal(a.position, other.position)
    with h5py.File(path) as f:
        link = dict(f["communication"].attrs)
        assert link["model"] == "gilbert_elliott" and link["seed"] == 3
        assert link["latency_steps"] == 5 and link["period_steps"] == 2
        assert link["timeout_steps"] == 100 and link["perfect"] == 0
        assert math.isclose(link["stationary_loss"], 0.25)
        assert 0.15 < f["metrics"].attrs["link_loss_measured"] < 0.35
    assert qs.open_result(path).link["seed"] == 3


# ----------------------------------------------------------------------------- config errors

BAD = [
    ("negative radius", "obstacles=[{kind: sphere, center: [0, 0, 9], radius: -1}]",
     "obstacles.0.sphere.radius"),
    ("rho0 zero", "obstacles=[{kind: cylinder, center: [0, 9], radius: 1, rho0: 0}]",
     "obstacles.0.cylinder.rho0"),
    ("eta negative", "obstacles=[{kind: sphere, center: [0, 0, 9], radius: 1, eta: -2}]",
     "obstacles.0.sphere.eta"),
    ("sphere centre shape", "obstacles=[{kind: sphere, center: [0, 9], radius: 1}]",
     "obstacles.0.sphere.center"),
    ("cylinder centre shape", "obstacles=[{kind: cylinder, center: [0, 9, 1], radius: 1}]",
     "obstacles.0.cylinder.center"),
    ("unknown kind", "obstacles=[{kind: cube, center: [0, 0, 9], radius: 1}]", "cube"),
    ("start inside", "obstacles=[{kind: cylinder, center: [25, 20], radius: 1}]",
     "Agent 1 (index 0) starts inside"),
    ("loss rate", "communication.loss.rate=1.5", "communication.loss.bernoulli.rate"),
    ("ge probability", "communication.loss={model: gilbert_elliott, p_good_bad: 2, "
     "p_bad_good: 0.1}", "communication.loss.gilbert_elliott.p_good_bad"),
    ("loss model", "communication.loss={model: erasure}", "erasure"),
    ("latency", "communication.latency=0.0005", "communication.latency"),
    ("latency negative", "communication.latency=-1", "communication.latency"),
    ("period", "communication.period=0", "communication.period"),
    ("timeout", "communication.timeout=0", "communication.timeout"),
    ("seed", "seed=-1", "seed"),
]


@pytest.mark.parametrize("label,override,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_obstacle_or_link_parameters_exit_2_naming_the_key(runner, tmp_path, label,
                                                                override, needle):
    r = invoke(runner, "swarm", CONFIGS / "formation.yaml", "--set", override,
               "--out", tmp_path / "o.h5")
    assert r.exit_code == 2, r.output
    msg = " ".join(r.stderr.split())
    assert needle in msg and "Traceback" not in msg, msg
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------- scenarios


@pytest.mark.slow
@pytest.mark.parametrize("name", ["obstacles", "lossy_comm"])
def test_new_scenarios_meet_their_expectations(name, tmp_path):
    r = qs.swarm(qs.load_config(CONFIGS / f"{name}.yaml"))
    failed = [f"{c.name}: expected {c.expected}, measured {c.measured}"
              for c in r.checks if not c.ok]
    assert not failed and r.checks, failed
    if name == "obstacles":
        assert r.metrics["obstacle_collisions"] == 0 and r.metrics["min_obstacle_clearance"] > 0
        # the obstacles are in the way: without their push the same flight hits them
        free = qs.swarm(qs.load_config(CONFIGS / f"{name}.yaml", set=[
            "obstacles=" + str([{**o, "eta": 0.0} for o in _obstacle_list(name)])]))
        assert free.metrics["obstacle_collisions"] >= 4
    else:
        assert abs(r.metrics["link_loss_measured"] - 0.2) < 0.01
        assert r.link["latency_steps"] == 10


def _obstacle_list(name: str) -> list[dict]:
    import yaml

    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())["obstacles"]


def test_obstacles_are_drawn_and_stored(tmp_path):
    r = qs.swarm(qs.load_config(CONFIGS / "obstacles.yaml",
                                set=["simulation.t_f=0.5", "expect={}"]))
    again = qs.open_result(r.save(tmp_path / "o.h5"))
    assert again.obstacles["kind"].tolist() == [1, 1, 1, 0]
    np.testing.assert_array_equal(again.obstacles["center"][3], [5.6, 2.0, 4.5])
    np.testing.assert_array_equal(again.obstacle_clearance, r.obstacle_clearance)
    assert r.metrics["min_obstacle_clearance"] == r.obstacle_clearance.min() > 0
    figs = again.plot()
    assert {"trajectories", "obstacles_xy"} <= set(figs)
    top = figs["obstacles_xy"].axes[0]
    assert len(top.patches) == 4  # one disc per obstacle


def test_compare_summarises_a_swarm_sweep_over_loss_rates(runner, tmp_path):
    import csv
    import json

    spec = tmp_path / "loss.yaml"
    spec.write_text(f"name: loss\nbase: {CONFIGS / 'large_swarm.yaml'}\n"
                    "set: {simulation.t_f: 1.0, communication.latency: 0.05, "
                    "expect: {collisions_max: 0, nodes_occupied: 4}}\n"
                    "grid:\n  communication.loss.rate: [0.0, 0.5]\nseeds: 2\n")
    out = tmp_path / "out"
    assert invoke(runner, "sweep", spec, "--sync", "--out-dir", out, "-q").exit_code in (0, 1)
    r = invoke(runner, "compare", out, "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert [c["configuration"] for c in doc["configurations"]] == [
        "communication.loss.rate=0.0", "communication.loss.rate=0.5"]
    rows = list(csv.DictReader((out / "compare" / "compare.csv").open()))
    direct = [qs.swarm(qs.load_config(CONFIGS / "large_swarm.yaml", set=[
        "simulation.t_f=1.0", "communication.latency=0.05", f"communication.loss.rate={p}",
        f"seed={s}", "expect={collisions_max: 0, nodes_occupied: 4}"]))
        for p in (0.0, 0.5) for s in (0, 1)]
    for row, pair in zip(rows, (direct[:2], direct[2:]), strict=True):
        loss = [d.metrics["link_loss_measured"] for d in pair]
        assert math.isclose(float(row["link_loss_measured_median"]), float(np.median(loss)))
        assert float(row["met:collisions"]) == np.mean(
            [d.metrics["collisions"] == 0 for d in pair])
        assert float(row["met:nodes_occupied"]) == np.mean(
            [d.metrics["nodes_occupied"] == 4 for d in pair])
    assert (out / "compare" / "sweep_metrics.png").is_file()
    assert "| metric | median | IQR | min | max |" in (out / "compare" / "compare.md").read_text()
