"""Tests of the swarm numerical core: APF gains and gradient, expressions, point masses, metrics."""

from __future__ import annotations

import ast
import inspect
import itertools
import math

import numpy as np
import pytest

from quadswarm_cli.errors import ConfigError
from quadswarm_cli.multiagent import apf, expressions, metrics, pointmass
from quadswarm_cli.multiagent.apf import (
    APFGains,
    gradient,
    gradient_reference,
    lemma_gains,
    potential,
)
from quadswarm_cli.multiagent.expressions import compile_expression
from quadswarm_cli.multiagent.pointmass import record_steps
from quadswarm_cli.multiagent.simulate import NodePlan, SwarmSetup, simulate_swarm

# ----------------------------------------------------------------------------- Lemma 4.3.2


def _lemma_f_derivatives(g: APFGains, n: int, m: int, dl: float, ds: float, d: float):
    """f, f', f'' of f(d) = A ka sqrt(d^2+cm^2) + B kr exp(-d^2/r), analytically."""
    A = m - (n - 1) * dl
    B = (n - 1) - m * ds
    q = d * d + g.cm**2
    e = math.exp(-d * d / g.r)
    f = A * g.ka * math.sqrt(q) + B * g.kr * e
    f1_att = A * g.ka * d / math.sqrt(q)
    f1_rep = -B * g.kr * (2 * d / g.r) * e
    f2 = A * g.ka * g.cm**2 / q**1.5 - B * g.kr * (2 / g.r) * e * (1 - 2 * d * d / g.r)
    return f, f1_att, f1_rep, f2


LEMMA_CASES = list(itertools.product([2, 4, 8, 20], [1, 2, 4], [1.0, 2.0, 3.0], [5.0, 30.0, 100.0]))


@pytest.mark.parametrize(("n", "m", "de", "cs"), LEMMA_CASES)
def test_lemma_gains_put_a_minimum_at_de(n, m, de, cs):
    dl = 0.2 * m / (n - 1)  # 20 % of the allowed range
    ds = 0.2 * (n - 1) / m
    g = lemma_gains(n, m, de, ka=m / 4, cm=0.5, cs=cs, dl=dl, ds=ds)
    assert g.a == g.r and g.kl == pytest.approx(dl * g.ka) and g.ks == pytest.approx(ds * g.kr)
    _, f1a, f1r, f2 = _lemma_f_derivatives(g, n, m, dl, ds, de)
    assert abs(f1a + f1r) <= 1e-8 * (abs(f1a) + abs(f1r))  # f'(de) = 0
    assert f2 > 0  # a minimum, not a maximum
    # the analytic f' agrees with a central difference of f (guards the test's own algebra)
    h = 1e-5 * de
    fp = _lemma_f_derivatives(g, n, m, dl, ds, de + h)[0]
    fm = _lemma_f_derivatives(g, n, m, dl, ds, de - h)[0]
    fd1 = (fp - fm) / (2 * h)
    x = 0.7 * de
    _, a1, r1, _ = _lemma_f_derivatives(g, n, m, dl, ds, x)
    fd2 = (
        _lemma_f_derivatives(g, n, m, dl, ds, x + h)[0]
        - _lemma_f_derivatives(g, n, m, dl, ds, x - h)[0]
    ) / (2 * h)
    assert fd2 == pytest.approx(a1 + r1, rel=1e-5, abs=1e-6 * abs(a1))
    assert abs(fd1) <= 1e-5 * abs(f1a)


def test_lemma_gains_without_nodes_use_cohesion():
    """M = 0: dl must be negative (long-range attraction between agents); still a minimum."""
    g = lemma_gains(10, 0, 3.0, ka=1.0, cm=0.5, cs=10.0, dl=-0.1, ds=0.0)
    assert g.kl < 0 < g.kr
    _, f1a, f1r, f2 = _lemma_f_derivatives(g, 10, 0, -0.1, 0.0, 3.0)
    assert abs(f1a + f1r) <= 1e-8 * (abs(f1a) + abs(f1r)) and f2 > 0


def test_lemma_branch_w_minus_1_values():
    """Hand check of one case: gamma = -cm^2/(de^2+cm^2) W_-1(-e^-cs)."""
    from scipy.special import lambertw

    g = lemma_gains(4, 2, 3.0, ka=0.5, cm=0.5, cs=30.0, dl=0.1, ds=0.1)
    gamma = -0.25 / 9.25 * lambertw(-math.exp(-30.0), -1).real
    assert gamma > 0.25 / 9.25  # W_-1 < -1: the branch that gives a minimum
    assert g.r == pytest.approx(2 * 0.25 / gamma, rel=1e-14)
    kr = (
        0.5
        * (2 - 3 * 0.1)
        / (3 - 2 * 0.1)
        * math.sqrt(math.exp(30.0) * 0.25 / (gamma * math.exp(gamma)))
    )
    assert g.kr == pytest.approx(kr, rel=1e-12)


BASE = dict(n_agents=4, n_nodes=2, de=3.0, ka=0.5, cm=0.5, cs=30.0, dl=0.1, ds=0.1)


@pytest.mark.parametrize(
    ("override", "needle", "key"),
    [
        (dict(ka=0.0), "ka > 0", "ka"),
        (dict(ka=-1.0), "ka > 0", "ka"),
        (dict(de=0.0), "de > 0", "de"),
        (dict(cm=-0.5), "cm > 0", "cm"),
        (dict(cs=1.0), "cs > 1", "cs"),
        (dict(cs=0.5), "cs > 1", "cs"),
        (dict(dl=2 / 3), "dl < M/(N-1)", "dl"),  # M/(N-1) = 2/3 exactly
        (dict(dl=5.0), "dl < M/(N-1)", "dl"),
        (dict(ds=1.5), "ds < (N-1)/M", "ds"),  # (N-1)/M = 1.5 exactly
        (dict(n_agents=1), "single_agent_gains", "n_agents"),
        (dict(n_nodes=-1), "n_nodes", "n_nodes"),
        (dict(de=float("nan")), "finite", "de"),
        (dict(cs=float("inf")), "finite", "cs"),
        (dict(cs=800.0), "Lambert", "cs"),  # exp(-800) underflows: W_-1(0) = -inf
        (dict(ka=1e300, cs=700.0), "kr", "cs"),  # kr overflows
    ],
)
def test_lemma_constraint_violations_are_config_errors(override, needle, key):
    kwargs = {**BASE, **override}
    with pytest.raises(ConfigError) as info:
        lemma_gains(**kwargs, path="swarm.apf")
    assert needle in info.value.message
    assert info.value.path == f"swarm.apf.{key}"
    # the message carries the value and the allowed range
    if "<" in needle or ">" in needle:
        assert "allowed" in info.value.message


def test_single_agent_rule():
    g = apf.single_agent_gains(ka=10.0, cm=10.0)
    assert (g.kr, g.kl, g.ks, g.a) == (0.0, 0.0, 0.0, 1.0)
    x = np.array([[3.0, 4.0, 0.0]])
    grad = gradient(x, np.zeros((1, 3)), g)
    # pure cone: grad = ka (x - nu) / sqrt(d^2 + cm^2)
    np.testing.assert_allclose(grad, 10.0 * x / math.sqrt(25 + 100), rtol=1e-14)
    with pytest.raises(ConfigError, match="ka"):
        apf.single_agent_gains(ka=0.0, cm=1.0)


def test_gains_object_refuses_nonsense():
    with pytest.raises(ConfigError, match="r"):
        APFGains(ka=1, ks=0, a=1, kr=1, r=0, kl=0, cm=1)
    with pytest.raises(ConfigError, match="finite"):
        APFGains(ka=float("nan"), ks=0, a=1, kr=1, r=1, kl=0, cm=1)


# ----------------------------------------------------------------------------- APF maths

GAINS = lemma_gains(6, 3, 2.0, ka=1.0, cm=0.5, cs=5.0, dl=0.1, ds=0.1)


def test_fa_fr_formulas():
    g = GAINS
    d = np.array([0.0, 0.5, 2.0, 7.0])
    np.testing.assert_allclose(
        apf.fa(d, g), g.ka / np.sqrt(d**2 + g.cm**2) + 2 * g.ks / g.a * np.exp(-(d**2) / g.a)
    )
    np.testing.assert_allclose(
        apf.fr(d, g), 2 * g.kr / g.r * np.exp(-(d**2) / g.r) + g.kl / np.sqrt(d**2 + g.cm**2)
    )


def test_potential_by_hand():
    g = GAINS
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    nodes = np.array([[0.0, 2.0, 0.0]])
    v = potential(x, nodes, g)
    d_node = np.array([2.0, math.sqrt(5.0)])
    node_term = g.ka * np.sqrt(d_node**2 + g.cm**2) - g.ks * np.exp(-(d_node**2) / g.a)
    pair_term = g.kr * math.exp(-1.0 / g.r) - g.kl * math.sqrt(1.0 + g.cm**2)
    np.testing.assert_allclose(v, node_term + pair_term, rtol=1e-14)


def test_gradient_signs():
    """-grad V pulls an agent to a far node and pushes two close agents apart."""
    g = GAINS
    far = gradient_reference(np.array([[10.0, 0, 0]]), np.zeros((1, 3)), g)
    assert far[0, 0] > 0 and far[0, 1] == 0  # descent direction -x: toward the node
    close = gradient_reference(np.array([[0.0, 0, 0], [0.3, 0, 0]]), np.zeros((0, 3)), g)
    assert close[0, 0] > 0 > close[1, 0]  # descent pushes 0 to -x and 1 to +x


def _scene(rng, n=6, m=3):
    x = rng.uniform(-3, 3, (n, 3))
    nodes = rng.uniform(-3, 3, (m, 3))
    return x, nodes


def _options(rng, n, m, x):
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)[np.triu_indices(n, 1)]
    # a radius well away from every pair distance, so small steps do not cross it
    candidates = np.linspace(d.min(), d.max(), 50)
    radius = float(candidates[np.argmax(np.min(np.abs(candidates[:, None] - d[None]), axis=1))])
    return {
        "node_mask": [None, np.arange(m) != 1],
        "neighbour_radius": [None, radius],
        "alive": [None, np.arange(n) != 2],
        "assignment": [None, np.array([0, -1, 2, 1, -1, 1][:n])],
    }


def _combos(opts):
    keys = list(opts)
    for values in itertools.product(*(opts[k] for k in keys)):
        yield dict(zip(keys, values, strict=True))


def test_gradient_reference_is_the_gradient_of_the_potential():
    rng = np.random.default_rng(7)
    n, m = 6, 3
    x, nodes = _scene(rng, n, m)
    h = 1e-6
    for opts in _combos(_options(rng, n, m, x)):
        grad = gradient_reference(x, nodes, GAINS, **opts)
        num = np.zeros_like(x)
        for i in range(n):
            for c in range(3):
                xp, xm = x.copy(), x.copy()
                xp[i, c] += h
                xm[i, c] -= h
                num[i, c] = (
                    potential(xp, nodes, GAINS, **opts)[i] - potential(xm, nodes, GAINS, **opts)[i]
                ) / (2 * h)
        np.testing.assert_allclose(grad, num, rtol=1e-6, atol=1e-6, err_msg=str(opts))


def test_dead_agents_are_as_if_removed():
    rng = np.random.default_rng(3)
    x, nodes = _scene(rng, 8, 2)
    alive = np.ones(8, bool)
    alive[[1, 5]] = False
    grad = gradient_reference(x, nodes, GAINS, alive=alive)
    assert np.all(grad[~alive] == 0)
    np.testing.assert_allclose(grad[alive], gradient_reference(x[alive], nodes, GAINS), rtol=1e-13)
    assert np.all(potential(x, nodes, GAINS, alive=alive)[~alive] == 0)


def test_radius_and_assignment_semantics():
    g = GAINS
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]])
    nodes = np.array([[0.0, 3.0, 0.0], [0.0, -3.0, 0.0]])
    # agent 0 with radius 2 feels agent 1 but not agent 2
    grad = gradient_reference(x, nodes, g, neighbour_radius=2.0)
    only_near = gradient_reference(x[:2], nodes, g)
    np.testing.assert_allclose(grad[0], only_near[0], rtol=1e-13)
    # assigned to node 1, agent 0 feels node 1 only; inactive node -> no attraction
    a = np.array([1, -1, -1])
    grad = gradient_reference(x, nodes, g, assignment=a)
    just = gradient_reference(x, nodes[1:], g)
    np.testing.assert_allclose(grad[0], just[0], rtol=1e-13)
    grad = gradient_reference(x, nodes, g, assignment=a, node_mask=np.array([True, False]))
    no_nodes = gradient_reference(x, nodes[:0], g)
    np.testing.assert_allclose(grad[0], no_nodes[0], rtol=1e-13)
    with pytest.raises(ConfigError, match="assignment"):
        gradient(x, nodes, g, assignment=np.array([0, 2, -1]))


def test_numba_gradient_equals_reference_for_all_options():
    rng = np.random.default_rng(11)
    n, m = 60, 4
    g = lemma_gains(n, m, 2.0, ka=1.0, cm=0.5, cs=30.0, dl=0.01, ds=0.01)
    x = np.c_[rng.uniform(-12, 12, (n, 2)), rng.uniform(-1, 1, n)]
    nodes = rng.uniform(-5, 5, (m, 3))
    opts = {
        "node_mask": [None, np.array([True, False, True, True])],
        "neighbour_radius": [None, 4.0],
        "alive": [None, rng.random(n) > 0.2],
        "assignment": [None, rng.integers(-1, m, n)],
    }
    worst = 0.0
    for o in _combos(opts):
        ref = gradient_reference(x, nodes, g, **o)
        methods = ["dense", "auto"] + (["pairs"] if o["neighbour_radius"] else [])
        for method in methods:
            got = gradient(x, nodes, g, **o, method=method)
            diff = float(np.max(np.abs(got - ref)))
            worst = max(worst, diff)
            assert diff <= 1e-9, (method, o, diff)
    assert np.max(np.abs(ref)) > 1.0  # the comparison is not between zeros
    print(f"max |numba - numpy| over all options: {worst:.2e}")


def test_vectorised_exp_is_within_one_ulp_of_numpy():
    """The kernels' own exp (apf._exp_nb) on its whole range [-700, 0]: a dense grid,
    the range ends, and the reduction's half-way points n ln2 / 2, where the rounding
    of n changes."""
    t = np.concatenate([-np.linspace(0.0, 700.0, 400_001), [0.0, -700.0, -1e-300],
                        -0.5 * math.log(2.0) * np.arange(1, 2000)])
    got = apf.exp_vectorised(t)
    ref = np.exp(t)
    assert np.max(np.abs(got - ref) / (ref * np.finfo(float).eps)) <= 1.0
    assert apf.exp_vectorised(np.array([0.0]))[0] == 1.0


@pytest.mark.parametrize("method", ["dense", "pairs"])
def test_gradient_bits_do_not_depend_on_the_thread_count(method):
    """The all-pairs and pair-list kernels sum into a fixed number of accumulators
    (apf.DENSE_CHUNKS, apf.PAIR_CHUNKS), so a run gives the same bits on 1 or more
    threads."""
    import numba

    rng = np.random.default_rng(2)
    n = 400  # above the serial kernel's size
    g = lemma_gains(n, 4, 2.0, ka=1.0, cm=1.0, cs=10.0, dl=0.001, ds=0.001)
    x = np.c_[rng.uniform(-30, 30, (n, 2)), rng.uniform(-1, 1, n)]
    nodes = rng.uniform(-5, 5, (4, 3))
    # pairs: a radius taking most of the 79,800 pairs, so several chunks of 4096
    radius = None if method == "dense" else 60.0
    before = numba.get_num_threads()
    runs = []
    try:
        for threads in range(1, numba.config.NUMBA_NUM_THREADS + 1):
            numba.set_num_threads(threads)
            runs.append(gradient(x, nodes, g, method=method, neighbour_radius=radius))
    finally:
        numba.set_num_threads(before)
    assert all(np.array_equal(r, runs[0]) for r in runs)
    np.testing.assert_allclose(runs[0], gradient_reference(x, nodes, g, neighbour_radius=radius),
                               rtol=0, atol=1e-9)


def test_kdtree_path_equals_all_pairs_path():
    rng = np.random.default_rng(5)
    n = apf.PAIRS_MIN_AGENTS + 200  # "auto" takes the cKDTree path here
    g = lemma_gains(n, 4, 3.0, ka=1.0, cm=0.5, cs=30.0, dl=0.2 * 4 / n, ds=0.2 * 4 / n)
    side = math.sqrt(n) * 1.5
    x = np.c_[rng.uniform(-side, side, (n, 2)), np.zeros(n)]
    nodes = np.array([[2.0, 2, 0], [-2, 2, 0], [2, -2, 0], [-2, -2, 0]])
    alive = rng.random(n) > 0.1
    for radius in (3.0, 6.0):
        dense = gradient(x, nodes, g, neighbour_radius=radius, alive=alive, method="dense")
        auto = gradient(x, nodes, g, neighbour_radius=radius, alive=alive)
        assert np.max(np.abs(auto - dense)) <= 1e-9
    # without a radius every pair counts: different from the radius-limited field
    full = gradient(x, nodes, g, alive=alive)
    assert np.max(np.abs(full - dense)) > 1e-3


def test_neighbour_list_gives_the_fresh_tree_gradient_while_agents_move():
    rng = np.random.default_rng(8)
    n = apf.PAIRS_MIN_AGENTS + 100
    g = lemma_gains(n, 2, 2.0, ka=1.0, cm=0.5, cs=10.0, dl=0.2 * 2 / n, ds=0.2 * 2 / n)
    side = math.sqrt(n) * 1.2
    x = np.c_[rng.uniform(-side, side, (n, 2)), np.zeros(n)]
    nodes = np.array([[3.0, 0, 0], [-3.0, 0, 0]])
    alive = np.ones(n, dtype=bool)
    verlet = apf.NeighbourList(3.0, skin=0.6)
    drift = rng.normal(size=(n, 3)) * [1, 1, 0]
    steps = 40
    for k in range(steps):
        if k == 25:
            alive[::7] = False  # a change of the live set forces a rebuild
        fresh = gradient(x, nodes, g, neighbour_radius=3.0, alive=alive, method="pairs")
        kept = gradient(x, nodes, g, neighbour_radius=3.0, alive=alive, method="pairs",
                        neighbours=verlet)
        np.testing.assert_allclose(kept, fresh, rtol=0, atol=1e-12)
        x = x + 0.02 * drift  # some agents cross the radius during the run
    assert 2 <= verlet.builds < steps / 4
    with pytest.raises(ValueError, match="radius"):
        gradient(x, nodes, g, neighbour_radius=2.0, neighbours=verlet)


def test_gradient_edge_sizes():
    g = GAINS
    assert gradient(np.zeros((0, 3)), np.zeros((2, 3)), g).shape == (0, 3)
    one = gradient(np.array([[1.0, 0, 0]]), np.zeros((0, 3)), g)
    np.testing.assert_array_equal(one, 0.0)


# ----------------------------------------------------------------------------- expressions


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("sin(0.5*t) + 3", lambda t: np.sin(0.5 * t) + 3),
        ("0.25*t", lambda t: 0.25 * t),
        ("5", lambda t: 5.0 + 0 * t),
        ("-t**2 + +t", lambda t: -(t**2) + t),
        ("2**-1 * t / 4 - 1", lambda t: 0.5 * t / 4 - 1),
        (
            "arctan2(t, 1) + minimum(t, 2) - maximum(t, 1)",
            lambda t: np.arctan2(t, 1) + np.minimum(t, 2) - np.maximum(t, 1),
        ),
        (
            "pi * e + abs(-t) + floor(t) + ceil(t)",
            lambda t: np.pi * np.e + t + np.floor(t) + np.ceil(t),
        ),
        (
            "sqrt(exp(log(t + 1))) + log10(t + 1) + tanh(t) + cosh(0*t) + sinh(t)",
            lambda t: np.sqrt(t + 1) + np.log10(t + 1) + np.tanh(t) + 1 + np.sinh(t),
        ),
        (
            "arcsin(t/100) + arccos(t/100) + arctan(t) + tan(t/10) + cos(t)",
            lambda t: (
                np.arcsin(t / 100) + np.arccos(t / 100) + np.arctan(t) + np.tan(t / 10) + np.cos(t)
            ),
        ),
    ],
)
def test_expressions_evaluate(text, expected):
    f = compile_expression(text, "nodes[0].x")
    t = np.linspace(0.0, 7.3, 11)
    got = f(t)
    assert isinstance(got, np.ndarray) and got.shape == t.shape
    np.testing.assert_allclose(got, expected(t), rtol=1e-13, atol=1e-13)
    scalar = f(1.7)
    assert isinstance(scalar, float)
    assert scalar == pytest.approx(float(expected(np.float64(1.7))), rel=1e-13)
    grid = f(t.reshape(1, 11, 1))
    assert grid.shape == (1, 11, 1)


def test_expression_numbers_are_accepted():
    assert compile_expression(2, "p")(np.zeros(3)).tolist() == [2.0, 2.0, 2.0]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("__import__('os')", "__import__"),
        ("t.__class__", "Attribute"),
        ("open('x')", "open"),
        ("(lambda: 1)()", "bare name"),
        ("[1][0]", "Subscript"),
        ("x", "'x'"),
        ("sin(x=t)", "keyword"),
        ("sin(*[t])", "Starred"),
        ("sin(t, t)", "argument"),
        ("np.sin(t)", "bare name"),
        ("t % 2", "Mod"),
        ("t > 1", "Compare"),
        ("t if t else 1", "IfExp"),
        ("'abc'", "literal"),
        ("True", "literal"),
        ("1j * t", "literal"),
        ("where(t, 1, 2)", "where"),
        ("sin(", "syntax"),
        ("t; t", "syntax"),
        ("", "syntax"),
        ("1" * 400 + "0" * 10, "literal too large"),
        ("-" * 3000 + "t", "characters"),
    ],
)
def test_expressions_refuse_everything_else(text, needle):
    with pytest.raises(ConfigError) as info:
        compile_expression(text, "nodes[1].y")
    assert needle.lower() in info.value.message.lower()
    assert info.value.path == "nodes[1].y"


def test_refused_expression_is_not_run(tmp_path):
    target = tmp_path / "pwned"
    for text in (
        f"open({str(target)!r}, 'w')",
        f"__import__('pathlib').Path({str(target)!r}).touch()",
    ):
        with pytest.raises(ConfigError):
            compile_expression(text, "p")
    assert not target.exists()


def test_expression_module_never_evals():
    tree = ast.parse(inspect.getsource(expressions))
    called = {
        n.func.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
    }
    assert not called & {"eval", "exec", "compile", "__import__"}


def test_non_finite_expression_values_are_config_errors():
    f = compile_expression("log(t)", "nodes[0].z")
    assert f(1.0) == 0.0
    with pytest.raises(ConfigError, match="t = 0"):
        f(np.array([1.0, 0.0]))
    with pytest.raises(ConfigError, match="not finite"):
        compile_expression("9**9**9", "p")(0.0)


# ----------------------------------------------------------------------------- point masses


def simulate_pointmass(x0, v0, nodes, g, K, phi_b, dt, n_steps, every=1, *, planar=True,
                       assignment=None, failures=(), moving=None):
    """A point-mass run of :func:`simulate_swarm`: fixed ``nodes (M, 3)``, or ``moving(t)``
    giving them. Returns ``(time, position, velocity)``."""
    if moving is None:
        nodes = np.asarray(nodes, dtype=float).reshape(-1, 3)
        positions = np.broadcast_to(nodes, (n_steps + 1, *nodes.shape))
    else:
        positions = np.stack([moving(k * dt) for k in range(n_steps + 1)])
    plan = NodePlan(positions=positions, active=np.ones(positions.shape[:2], dtype=bool))
    setup = SwarmSetup(
        model="pointmass", x0=np.asarray(x0, dtype=float), apf=g, K=np.asarray(K, dtype=float),
        phi_b=phi_b, dt=dt, n_steps=n_steps, nodes=plan, every=every, planar=planar,
        failures=tuple(failures), assignment=assignment, v0=v0,
    )
    r = simulate_swarm(setup)
    return r.time, r.position, r.velocity


def test_record_steps():
    assert record_steps(10, 3).tolist() == [0, 3, 6, 9, 10]
    assert record_steps(9, 3).tolist() == [0, 3, 6, 9]
    assert record_steps(0, 5).tolist() == [0]


def test_one_step_is_exact_for_held_control():
    g = apf.single_agent_gains(ka=1.0, cm=0.5)
    x0 = np.array([[1.0, -2.0, 0.5]])
    v0 = np.array([[0.3, 0.1, -0.2]])
    nodes = np.array([[0.0, 0.0, 0.0]])
    K, phi_b, dt = np.array([2.0, 3.0, 4.0]), 0.5, 0.05
    t, pos, vel = simulate_pointmass(x0, v0, nodes, g, K, phi_b, dt, 1, planar=False)
    grad = gradient(x0, nodes, g)
    u = -K * np.clip((v0 + grad) / phi_b, -1, 1)  # (4.83)
    np.testing.assert_allclose(pos[1], x0 + v0 * dt + u * dt**2 / 2, rtol=1e-15)
    np.testing.assert_allclose(vel[1], v0 + u * dt, rtol=1e-15)
    np.testing.assert_array_equal(t, [0.0, dt])


def test_single_agent_flies_to_node_in_3d():
    g = apf.single_agent_gains(ka=1.0, cm=0.5)
    node = np.array([[1.0, 2.0, 3.0]])
    t, pos, vel = simulate_pointmass(
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        node,
        g,
        np.full(3, 2.0),
        0.5,
        0.01,
        3000,
        100,
        planar=False,
    )
    assert np.linalg.norm(pos[-1, 0] - node[0]) < 1e-3
    assert np.linalg.norm(vel[-1, 0]) < 1e-3


def test_planar_holds_z_even_when_the_node_is_off_plane():
    g = apf.single_agent_gains(ka=1.0, cm=0.5)
    node = np.array([[1.0, 1.0, 4.0]])
    x0 = np.array([[0.0, 0.0, -1.0]])
    v0 = np.array([[0.0, 0.0, 3.0]])
    K = np.full(3, 2.0)
    t, pos, vel = simulate_pointmass(x0, v0, node, g, K, 0.5, 0.01, 5000, 50, planar=True)
    assert np.all(pos[:, 0, 2] == -1.0) and np.all(vel[:, 0, 2] == 0.0)
    np.testing.assert_allclose(pos[-1, 0, :2], [1.0, 1.0], atol=1e-3)
    _, pos3, _ = simulate_pointmass(x0, v0, node, g, K, 0.5, 0.01, 5000, 50, planar=False)
    assert abs(pos3[-1, 0, 2] - 4.0) < 1e-3


def _grid(n, spacing=4.0, offset=(6.0, -3.0), z=0.0):
    side = math.ceil(math.sqrt(n))
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    p = np.c_[gx.ravel() * spacing + offset[0], gy.ravel() * spacing + offset[1]][:n]
    return np.c_[p, np.full(n, z)]


REST_FRACTION = 0.4  # documented bound: no pair ever closer than 0.4 de
REST_SPEED = 1e-3  # m/s


@pytest.mark.parametrize(("n", "m"), [(4, 1), (4, 2), (8, 2), (8, 4), (20, 1), (20, 4)])
def test_planar_swarm_comes_to_rest_without_collisions(n, m):
    """Thesis-like point-mass swarm (Figs 4.9-4.11): ka = 1, de = 3, cs = 10, cm = 0.5,
    dl = ds = 0.2 M/N, K = 2, phi_b = 0.5, dt = 10 ms, 150 s."""
    de = 3.0
    g = lemma_gains(n, m, de, ka=1.0, cm=0.5, cs=10.0, dl=0.2 * m / n, ds=0.2 * m / n)
    ang = 2 * np.pi * np.arange(m) / m
    z = 1.5
    nodes = np.c_[3 * np.cos(ang), 3 * np.sin(ang), np.full(m, z)]
    x0 = _grid(n, z=z)
    v0 = np.zeros_like(x0)
    v0[:, 2] = 0.7  # planar: forced to 0
    t, pos, vel = simulate_pointmass(
        x0, v0, nodes, g, np.full(3, 2.0), 0.5, 0.01, 15000, every=50, planar=True
    )
    speed = np.linalg.norm(vel[-1], axis=1)
    d_min, t_min = metrics.closest_approach(t, pos)
    print(
        f"N={n} M={m}: closest approach {d_min:.3f} m at t={t_min:.1f} s "
        f"= {d_min / de:.2f} de (de = {de} m); final max speed {speed.max():.1e} m/s"
    )
    assert np.all(pos[:, :, 2] == z) and np.all(vel[:, :, 2] == 0)
    assert speed.max() < REST_SPEED
    assert d_min > REST_FRACTION * de
    # every node has an agent close by, the swarm sits around the nodes
    assert np.all(metrics.node_distances(pos, None, nodes)[-1] < de)


def test_assigned_agents_take_their_nodes():
    """Fig 4.13: nodes on a line; each agent assigned to one node sits on it, while the
    same swarm without assignment settles elsewhere."""
    n = 4
    g = lemma_gains(n, n, 3.0, ka=1.0, cm=0.5, cs=10.0, dl=0.2, ds=0.2)
    nodes = np.c_[np.arange(n) * 6.0, np.zeros(n), np.zeros(n)]
    x0 = np.c_[9.0 + 3.5 * (np.arange(n) - 1.5), np.full(n, 20.0), np.zeros(n)]
    assignment = np.arange(n)
    runs = {}
    for key, a in (("assigned", assignment), ("free", None)):
        t, pos, vel = simulate_pointmass(
            x0, np.zeros((n, 3)), nodes, g, np.full(3, 2.0), 0.5, 0.01, 12000, 100, assignment=a
        )
        runs[key] = np.linalg.norm(pos[-1] - nodes, axis=1)
        assert metrics.closest_approach(t, pos)[0] > REST_FRACTION * 3.0
        assert np.linalg.norm(vel[-1], axis=1).max() < REST_SPEED
    assert np.all(runs["assigned"] < 0.1), runs
    assert np.max(runs["free"]) > 1.0, runs


def test_dead_agents_freeze_and_are_ignored():
    g = lemma_gains(3, 2, 3.0, ka=1.0, cm=0.5, cs=10.0, dl=0.1, ds=0.1)
    nodes = np.array([[3.0, 0, 0], [-3.0, 0, 0]])
    x0 = np.array([[0.0, 1.0, 0], [5.0, 5.0, 0], [-5.0, 5.0, 0]])
    v0 = np.array([[0.0, 0, 0], [0.5, 0, 0], [0, -0.3, 0]])
    K = np.full(3, 2.0)
    t, pos, vel = simulate_pointmass(x0, v0, nodes, g, K, 0.5, 0.01, 2000, 10,
                                     failures=[(0, 0.0)])
    # dead from the start, at rest: a planar dead agent stays where it is
    np.testing.assert_array_equal(pos[:, 0], np.broadcast_to(x0[0], pos[:, 0].shape))
    assert np.all(vel[:, 0] == 0)
    t2, pos2, _ = simulate_pointmass(x0[1:], v0[1:], nodes, g, K, 0.5, 0.01, 2000, 10)
    np.testing.assert_allclose(pos[:, 1:], pos2, rtol=0, atol=1e-12)


def test_agent_failure_mid_run():
    """An agent that dies at t = 2 s brakes to rest (planar: ``u = -K sat(x'/phi_b)``);
    before that it moved."""
    g = lemma_gains(3, 1, 3.0, ka=1.0, cm=0.5, cs=10.0, dl=0.1, ds=0.1)
    x0 = _grid(3)
    K, phi_b = 2.0, 0.5
    t, pos, vel = simulate_pointmass(x0, np.zeros((3, 3)), np.zeros((1, 3)), g, np.full(3, K),
                                     phi_b, 0.01, 500, 10, failures=[(0, 2.0)])
    after = t >= 2.0
    assert np.ptp(pos[~after, 0, 0]) > 0.1
    k = np.argmax(after)
    speed = np.linalg.norm(vel[k, 0])
    # braking distance: at most v^2 / (2 K) at full thrust plus v phi_b / K in the boundary layer
    travel = np.linalg.norm(pos[after, 0] - pos[k, 0], axis=1).max()
    assert 0 < travel <= speed**2 / (2 * K) + speed * phi_b / K + 1e-9
    assert np.linalg.norm(vel[-1, 0]) < 1e-4 * max(speed, 1e-3)


def test_moving_nodes_from_expressions_are_tracked():
    """A single agent follows a node moving along x = 0.25 t (Fig 4.5 style)."""
    fx = compile_expression("0.25*t", "nodes[0].x")
    g = apf.single_agent_gains(ka=1.0, cm=0.5)

    def nodes_fn(t):
        return np.array([[fx(t), 2.0, 0.0]])

    t, pos, _ = simulate_pointmass(np.zeros((1, 3)), np.zeros((1, 3)), None, g, np.full(3, 2.0),
                                   0.5, 0.01, 4000, 100, moving=nodes_fn)
    # steady tracking lag of a gradient flow x' = -grad V at speed 0.25: small
    assert abs(pos[-1, 0, 0] - 0.25 * t[-1]) < 0.2 and abs(pos[-1, 0, 1] - 2.0) < 1e-3


# ----------------------------------------------------------------------------- metrics


def _line(xs):
    """(T, N) x coordinates -> (T, N, 3) positions on the x axis."""
    xs = np.asarray(xs, dtype=float)
    return np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=-1)


def test_min_pairwise_distance_and_closest_approach():
    pos = _line([[0, 1, 3], [0, 0.5, 3], [0, 0.1, 3]])
    alive = np.array([[1, 1, 1], [1, 1, 1], [1, 0, 1]], bool)
    d = metrics.min_pairwise_distance(pos, alive)
    np.testing.assert_allclose(d, [1.0, 0.5, 3.0])
    assert metrics.closest_approach(np.array([0.0, 0.5, 1.0]), pos, alive) == (0.5, 0.5)
    lonely = np.array([[1, 0, 0]] * 3, bool)
    assert np.all(np.isinf(metrics.min_pairwise_distance(pos, lonely)))


def test_collision_events():
    sep = [2, 0.5, 0.5, 2, 0.4, 1.0]  # 1.0 is not < 1.0
    pos = _line([[0, s] for s in sep])
    assert metrics.collision_events(pos, None, 1.0) == 2
    pos = _line([[0, 0.5], [0, 0.5], [0, 0.5]])
    assert metrics.collision_events(pos, None, 1.0) == 1
    alive = np.array([[1, 1], [1, 0], [1, 1]], bool)  # death separates two contacts
    assert metrics.collision_events(pos, alive, 1.0) == 2


def test_kdtree_metrics_equal_dense_metrics(monkeypatch):
    rng = np.random.default_rng(2)
    t, n = 12, 40
    pos = np.cumsum(rng.normal(0, 0.3, (t, n, 3)), axis=0) + rng.uniform(-4, 4, (1, n, 3))
    alive = rng.random((t, n)) > 0.15
    dense_d = metrics.min_pairwise_distance(pos, alive)
    dense_c = metrics.collision_events(pos, alive, 1.0)
    monkeypatch.setattr(metrics, "DENSE_MAX_AGENTS", 1)
    np.testing.assert_allclose(metrics.min_pairwise_distance(pos, alive), dense_d, rtol=1e-12)
    assert metrics.collision_events(pos, alive, 1.0) == dense_c
    assert dense_c > 0


def test_node_distances_and_occupancy():
    pos = np.array([[[1.0, 0, 0], [0, 2.0, 0]]])
    nodes = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    np.testing.assert_allclose(metrics.node_distances(pos, None, nodes)[-1], [1.0, 9.0])
    assert metrics.nodes_occupied(pos, None, nodes, 1.5).tolist() == [True, False]
    dead0 = np.array([[False, True]])
    np.testing.assert_allclose(metrics.node_distances(pos, dead0, nodes)[-1], [2.0, math.sqrt(104)])
    assert metrics.nodes_occupied(pos, dead0, nodes, 1.5).tolist() == [False, False]
    inactive = metrics.node_distances(pos, None, nodes, np.array([True, False]))[-1]
    assert inactive[0] == 1.0 and np.isnan(inactive[1])


def test_settle_time():
    time = np.arange(6.0)
    speeds = np.array([1, 0.5, 0.001, 0.2, 0.001, 0.0])
    vel = np.zeros((6, 2, 3))
    vel[:, 0, 1] = speeds
    assert metrics.settle_time(time, vel, None, 0.01) == 4.0
    vel[-1, 0, 1] = 0.02
    assert math.isnan(metrics.settle_time(time, vel, None, 0.01))
    alive = np.ones((6, 2), bool)
    alive[:, 0] = False  # only the dead agent moves
    assert metrics.settle_time(time, vel, alive, 0.01) == 0.0


def test_centroid_offset():
    pos = np.array([[[0.0, 0, 0], [2.0, 0, 0]], [[0.0, 0, 0], [4.0, 0, 0]]])
    nodes = np.array([[1.0, 1, 0], [1.0, 3, 0]])
    np.testing.assert_allclose(metrics.centroid_offset(pos, None, nodes), [2.0, math.sqrt(5)])
    np.testing.assert_allclose(
        metrics.centroid_offset(pos, None, nodes, np.array([True, False])), [1.0, math.sqrt(2)]
    )
    alive = np.array([[True, False], [False, False]])
    got = metrics.centroid_offset(pos, alive, np.broadcast_to(nodes, (2, 2, 3)))
    assert got[0] == pytest.approx(math.sqrt(1 + 4)) and np.isnan(got[1])


def test_swarm_metrics_bundle():
    time = np.array([0.0, 1.0])
    pos = _line([[0, 3], [0, 0.5]])
    vel = np.zeros((2, 2, 3))
    nodes = np.array([[0.0, 0, 0]])
    m = metrics.swarm_metrics(
        time, pos, vel, None, nodes, collision_radius=1.0, occupied_tol=0.1, speed_threshold=0.1
    )
    assert (m.closest_distance, m.closest_time, m.collisions) == (0.5, 1.0, 1)
    assert m.occupied.tolist() == [True] and m.settle_time == 0.0
    np.testing.assert_allclose(m.centroid_offset, [1.5, 0.25])


def test_pointmass_module_is_pure():
    src = inspect.getsource(pointmass) + inspect.getsource(apf) + inspect.getsource(metrics)
    assert "print(" not in src and "open(" not in src
