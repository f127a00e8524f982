"""Tests of the PSO backend ``quadswarm_cli.tuning.pso`` (docs/model.md section 4)."""

from __future__ import annotations

import io
import json
import math

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadswarm_cli.tuning.pso import (
    PSOState,
    initialize,
    pso_weights,
    reflect,
    run,
    step,
)

D = 8

# ---------------------------------------------------------------------------
# test functions, all with the minimum away from 0 and from the box centre
# ---------------------------------------------------------------------------

SPHERE_LO, SPHERE_HI = np.full(D, -10.0), np.full(D, 15.0)  # centre 2.5
SPHERE_MIN = np.array([-3.5, 6.2, -2.6, 8.1, 5.3, -4.4, 7.7, -3.0])


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum((x - SPHERE_MIN) ** 2, axis=1)


ACKLEY_LO, ACKLEY_HI = np.full(D, -20.0), np.full(D, 30.0)  # centre 5
ACKLEY_MIN = np.array([-3.3, 12.6, -1.8, 14.1, 11.4, -4.7, 13.3, -2.2])


def ackley(x: np.ndarray) -> np.ndarray:
    z = x - ACKLEY_MIN
    return (
        -20.0 * np.exp(-0.2 * np.sqrt(np.mean(z**2, axis=1)))
        - np.exp(np.mean(np.cos(2.0 * np.pi * z), axis=1))
        + 20.0
        + math.e
    )


ROSEN_LO, ROSEN_HI = np.full(D, -5.0), np.full(D, 10.0)  # centre 2.5
ROSEN_SHIFT = 3.0  # minimum at x = 4 in every coordinate


def rosenbrock(x: np.ndarray) -> np.ndarray:
    z = x - ROSEN_SHIFT
    return np.sum(100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2, axis=1)


def small_problem(n: int = 6, dim: int = 3):
    lo = np.array([-2.0, 0.5, -7.0])[:dim]
    hi = np.array([3.0, 4.0, -1.0])[:dim]
    centre = np.array([1.2, 3.1, -5.5])[:dim]
    return (lambda x: np.sum((x - centre) ** 2, axis=1)), lo, hi, n


def assert_states_equal(a: PSOState, b: PSOState) -> None:
    da, db = a.to_arrays(), b.to_arrays()
    assert da.keys() == db.keys()
    for key in da:
        assert da[key].dtype == db[key].dtype, key
        assert np.array_equal(da[key], db[key]), key


# ---------------------------------------------------------------------------
# weights (3.2)
# ---------------------------------------------------------------------------


def test_weights_closed_form_at_start_middle_end():
    kf = 100
    W, P, G = pso_weights(0, kf)
    assert W == pytest.approx(1.0, rel=1e-15)
    assert G == pytest.approx(math.exp(-4.0), rel=1e-15)
    assert P == pytest.approx(1.0 - math.exp(-4.0), rel=1e-15)

    W, P, G = pso_weights(kf // 2, kf)
    assert W == pytest.approx(math.exp(-2.0), rel=1e-15)
    assert G == pytest.approx(math.exp(-2.0), rel=1e-15)
    assert P == pytest.approx(1.0 - math.exp(-2.0), rel=1e-15)

    W, P, G = pso_weights(kf, kf)
    assert W == pytest.approx(math.exp(-4.0), rel=1e-15)
    assert G == pytest.approx(1.0, rel=1e-15)
    assert P == pytest.approx(0.0, abs=1e-15)


def test_weights_accept_array_k_and_match_scalar_values():
    kf = 7
    k = np.arange(kf + 1)
    W, P, G = pso_weights(k, kf)
    assert W.shape == P.shape == G.shape == k.shape
    for i in range(kf + 1):
        w, p, g = pso_weights(i, kf)
        assert (W[i], P[i], G[i]) == (w, p, g)
        assert w == pytest.approx(math.exp(-4.0 * i / kf), rel=1e-15)
        assert g == pytest.approx(math.exp(4.0 * (i / kf - 1.0)), rel=1e-15)
    # inertia decreases, global attraction increases, P + G = 1
    assert np.all(np.diff(W) < 0) and np.all(np.diff(G) > 0)
    np.testing.assert_allclose(P + G, 1.0, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------
# reflection
# ---------------------------------------------------------------------------


@st.composite
def box_and_inside_points(draw, max_abs_lo=1e6, min_width=1e-3, max_width=1e6):
    dim = draw(st.integers(1, 4))
    n = draw(st.integers(1, 3))
    lo = draw(hnp.arrays(np.float64, dim, elements=st.floats(-max_abs_lo, max_abs_lo)))
    width = draw(hnp.arrays(np.float64, dim, elements=st.floats(min_width, max_width)))
    hi = lo + width
    u = draw(hnp.arrays(np.float64, (n, dim), elements=st.floats(0.0, 1.0)))
    x = np.clip(lo + u * (hi - lo), lo, hi)
    return lo, hi, x


huge_velocities = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_reflect_lands_inside_for_any_finite_velocity(data):
    lo, hi, x = data.draw(box_and_inside_points())
    v = data.draw(hnp.arrays(np.float64, x.shape, elements=huge_velocities))
    moved = x + v
    xr, vr = reflect(moved, v, lo, hi)
    assert np.all(xr >= lo) and np.all(xr <= hi)
    outside = (moved < lo) | (moved > hi)
    # velocity flips once where out of bounds, and nothing else changes
    assert np.array_equal(vr[outside], -v[outside])
    assert np.array_equal(vr[~outside], v[~outside])
    assert np.array_equal(xr[~outside], moved[~outside])


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_reflect_leaves_inside_coordinates_unchanged(data):
    lo, hi, x = data.draw(box_and_inside_points())
    v = data.draw(hnp.arrays(np.float64, x.shape, elements=huge_velocities))
    xr, vr = reflect(x, v, lo, hi)
    assert np.array_equal(xr, x)
    assert np.array_equal(vr, v)
    assert xr is not x and vr is not v  # new arrays, inputs untouched


@settings(max_examples=200, deadline=None)
@given(
    lo=st.floats(-1e4, 1e4),
    width=st.floats(1e-2, 1e4),
    frac=st.floats(1e-3, 0.999),
    vel=st.floats(-1e3, 1e3),
)
def test_reflect_single_overshoot_is_a_mirror_at_the_bound(lo, width, frac, vel):
    hi = lo + width
    d = frac * (hi - lo)
    x = np.array([[hi + d, lo - d]])
    v = np.array([[vel, -vel]])
    xr, vr = reflect(x, v, np.array([lo, lo]), np.array([hi, hi]))
    tol = 1e-12 * (abs(lo) + abs(hi))
    assert xr[0, 0] == pytest.approx(hi - d, abs=tol)
    assert xr[0, 1] == pytest.approx(lo + d, abs=tol)
    assert np.array_equal(vr, -v)


def reflect_by_repeated_mirroring(x: float, lo: float, hi: float) -> float:
    """Reference: mirror by whichever bound is crossed until inside."""
    while x < lo or x > hi:
        x = 2.0 * hi - x if x > hi else 2.0 * lo - x
    return x


@settings(max_examples=200, deadline=None)
@given(
    lo=st.floats(-100.0, 100.0),
    width=st.floats(0.1, 100.0),
    frac=st.floats(0.0, 1.0),
    widths_moved=st.floats(-20.0, 20.0),
)
def test_reflect_closed_form_equals_repeated_mirroring(lo, width, frac, widths_moved):
    hi = lo + width
    x = lo + frac * (hi - lo) + widths_moved * (hi - lo)
    xr, _ = reflect(np.array([[x]]), np.array([[1.0]]), np.array([lo]), np.array([hi]))
    expected = reflect_by_repeated_mirroring(x, lo, hi)
    assert xr[0, 0] == pytest.approx(expected, abs=1e-9 * (1.0 + abs(lo) + 20.0 * width))


def test_reflect_multiple_mirrorings_examples():
    lo, hi = np.array([0.0, 0.0, -1.0]), np.array([1.0, 1.0, 1.0])
    # 2.3 -> -0.3 -> 0.3;  -1.2 -> 1.2 -> 0.8;  9.5 -> -7.5 -> 5.5 -> -3.5 -> 1.5 -> 0.5
    x = np.array([[2.3, -1.2, 9.5]])
    v = np.array([[5.0, -3.0, 11.0]])
    xr, vr = reflect(x, v, lo, hi)
    np.testing.assert_allclose(xr, [[0.3, 0.8, 0.5]], rtol=0, atol=1e-12)
    assert np.array_equal(vr, -v)  # one sign flip, whatever the number of mirrorings


def test_reflect_result_is_inside_despite_rounding():
    # For this box lo + (hi - lo) rounds above hi, so an unclipped mirror of a point one ulp
    # past hi (or of hi + 2 (hi - lo), or lo - (hi - lo)) would land outside.
    lo, hi = -0.0007593326686787805, 939.2086239467275
    w = hi - lo
    x = np.array([[np.nextafter(hi, np.inf), hi + 2.0 * w, lo - w]])
    xr, vr = reflect(x, np.ones((1, 3)), np.full(3, lo), np.full(3, hi))
    assert np.all(xr <= hi) and np.all(xr >= lo)
    np.testing.assert_allclose(xr, hi, rtol=1e-15)
    assert np.array_equal(vr, -np.ones((1, 3)))


# ---------------------------------------------------------------------------
# convergence on standard test functions (8 dimensions)
#
# The (3.2) schedule has P + G = 1 with r1, r2 in [0, 1): the attraction never
# overshoots the bests, and the inertia W(k) = exp(-4 k/kf) dies after about
# sqrt(kf) steps, so the swarm mostly contracts inside the hull of its random
# start. Precision therefore comes from many particles, not many steps.
# Tolerances below hold with a margin over 200 seeds (seeds 0..199) each.
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("r_mode", "cost_tol", "x_tol"),
    [("particle", 0.1, 0.5), ("dimension", 5e-3, 0.05)],
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pso_finds_shifted_sphere_minimum(seed, r_mode, cost_tol, x_tol):
    hist = run(sphere, SPHERE_LO, SPHERE_HI, 4000, 100, np.random.default_rng(seed), r_mode)
    best = hist[-1]
    assert best.gbest_cost < cost_tol
    assert np.max(np.abs(best.gbest - SPHERE_MIN)) < x_tol
    assert sphere(best.gbest[None])[0] == best.gbest_cost


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pso_finds_ackley_global_minimum(seed):
    # The nearest local minima of Ackley in 8-D cost about 1.3, so 0.05 means the global one.
    hist = run(ackley, ACKLEY_LO, ACKLEY_HI, 4000, 100, np.random.default_rng(seed), "dimension")
    best = hist[-1]
    assert best.gbest_cost < 0.05
    assert np.max(np.abs(best.gbest - ACKLEY_MIN)) < 0.02


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pso_reaches_rosenbrock_valley(seed):
    # The curved 8-D valley defeats this PSO: it ends in the valley (cost < 25; the best random
    # start costs > 400, the box centre 410, x = 0 about 1e5), not at the minimum (cost 0).
    hist = run(rosenbrock, ROSEN_LO, ROSEN_HI, 2000, 100, np.random.default_rng(seed))
    assert hist[-1].gbest_cost < 25.0


# ---------------------------------------------------------------------------
# the algorithm itself
# ---------------------------------------------------------------------------


def test_initialize_uses_the_better_of_two_points_and_their_difference():
    f, lo, hi, n = small_problem()
    batches = []

    def recording(x):
        batches.append(x.copy())
        return f(x)

    s = initialize(recording, lo, hi, n, np.random.default_rng(3))
    assert len(batches) == 1 and batches[0].shape == (2 * n, lo.size)
    pts = batches[0]
    assert np.all(pts >= lo) and np.all(pts <= hi)
    a, b = pts[:n], pts[n:]
    a_better = f(a) <= f(b)
    better = np.where(a_better[:, None], a, b)
    worse = np.where(a_better[:, None], b, a)
    assert np.array_equal(s.x, better)
    assert np.array_equal(s.pbest, better)
    assert np.array_equal(s.v, better - worse)
    assert np.array_equal(s.cost, f(better))
    assert np.array_equal(s.pbest_cost, f(better))
    j = int(np.argmin(f(better)))
    assert np.array_equal(s.gbest, better[j]) and s.gbest_cost == f(better)[j]
    assert (s.k, s.evaluations) == (0, 2 * n)


def test_initialize_ties_keep_the_first_point_and_the_lowest_index():
    batches = []

    def flat(x):
        batches.append(x.copy())
        return np.zeros(len(x))

    s = initialize(flat, np.zeros(2), np.ones(2), 5, np.random.default_rng(0))
    assert np.array_equal(s.x, batches[0][:5])  # row j beats row N + j on a tie
    assert np.array_equal(s.v, batches[0][:5] - batches[0][5:])
    assert np.array_equal(s.gbest, s.pbest[0])


@pytest.mark.parametrize(("r_mode", "r_cols"), [("particle", 1), ("dimension", 3)])
def test_step_is_equation_3_1_with_the_documented_draws(r_mode, r_cols):
    f, lo, hi, n = small_problem()
    kf = 10
    rng = np.random.default_rng(11)
    s = initialize(f, lo, hi, n, rng)
    s = step(s, f, lo, hi, kf, rng, r_mode)  # k = 1: a state with v, pbest and gbest all set

    replay = np.random.default_rng()
    replay.bit_generator.state = rng.bit_generator.state
    new = step(s, f, lo, hi, kf, rng, r_mode)

    r1 = replay.random((n, r_cols))
    r2 = replay.random((n, r_cols))
    W, P, G = pso_weights(s.k, kf)
    v = W * s.v + P * r1 * (s.pbest - s.x) + G * r2 * (s.gbest - s.x)
    x, v = reflect(s.x + v, v, lo, hi)
    np.testing.assert_allclose(new.v, v, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(new.x, x, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(new.cost, f(new.x))
    # r1 then r2, and nothing else, were drawn
    assert rng.bit_generator.state == replay.bit_generator.state

    improved = new.cost < s.pbest_cost
    assert np.array_equal(new.pbest[improved], new.x[improved])
    assert np.array_equal(new.pbest[~improved], s.pbest[~improved])
    assert np.array_equal(new.pbest_cost, np.minimum(s.pbest_cost, new.cost))
    assert new.gbest_cost == min(s.gbest_cost, new.cost.min())
    assert (new.k, new.evaluations) == (s.k + 1, s.evaluations + n)


def test_step_does_not_mutate_its_input():
    f, lo, hi, n = small_problem()
    rng = np.random.default_rng(5)
    s = initialize(f, lo, hi, n, rng)
    before = s.to_arrays()
    new = step(s, f, lo, hi, 4, rng)
    assert new is not s
    for key, value in s.to_arrays().items():
        assert np.array_equal(value, before[key]), key


def test_objective_batches_and_monotone_global_best():
    f, lo, hi, n = small_problem(n=7)
    kf = 6
    shapes = []

    def counting(x):
        shapes.append(x.shape)
        return f(x)

    seen = []
    hist = run(counting, lo, hi, n, kf, np.random.default_rng(8), callback=seen.append)
    assert shapes == [(2 * n, 3)] + [(n, 3)] * kf
    assert len(hist) == kf + 1 and [s.k for s in hist] == list(range(kf + 1))
    assert [id(s) for s in seen] == [id(s) for s in hist]
    assert [s.evaluations for s in hist] == [2 * n + k * n for k in range(kf + 1)]
    g = np.array([s.gbest_cost for s in hist])
    assert np.all(np.diff(g) <= 0)
    assert g[-1] < g[0]  # it does improve on a convex problem
    for prev, cur in zip(hist, hist[1:], strict=False):
        assert np.all(cur.pbest_cost <= prev.pbest_cost)
    for s in hist:
        assert s.gbest_cost == s.pbest_cost.min()
        assert np.array_equal(s.gbest, s.pbest[np.argmin(s.pbest_cost)])
        assert np.array_equal(s.pbest_cost, f(s.pbest))
        assert np.all(s.x >= lo) and np.all(s.x <= hi)


def test_same_seed_same_history_different_seed_different():
    f, lo, hi, n = small_problem()
    a = run(f, lo, hi, n, 8, np.random.default_rng(42))
    b = run(f, lo, hi, n, 8, np.random.default_rng(42))
    c = run(f, lo, hi, n, 8, np.random.default_rng(43))
    for sa, sb in zip(a, b, strict=True):
        assert_states_equal(sa, sb)
    assert not np.array_equal(a[0].x, c[0].x)
    assert not np.array_equal(a[-1].x, c[-1].x)


def test_r_modes_give_different_histories_for_the_same_seed():
    f, lo, hi, n = small_problem()
    a = run(f, lo, hi, n, 5, np.random.default_rng(1), "particle")
    b = run(f, lo, hi, n, 5, np.random.default_rng(1), "dimension")
    assert_states_equal(a[0], b[0])  # the initialisation does not depend on r_mode
    assert not np.array_equal(a[1].x, b[1].x)


def test_resume_from_checkpoint_equals_uninterrupted_run():
    f, lo, hi, n = small_problem(n=9)
    kf, split = 12, 5
    full = run(f, lo, hi, n, kf, np.random.default_rng(2024), "dimension")

    rng = np.random.default_rng(2024)
    s = initialize(f, lo, hi, n, rng)
    for _ in range(split):
        s = step(s, f, lo, hi, kf, rng, "dimension")
    # checkpoint through a file-like round trip, as an HDF5 writer would
    buf = io.BytesIO()
    np.savez(buf, **s.to_arrays())
    rng_json = json.dumps(rng.bit_generator.state)
    del s, rng

    buf.seek(0)
    with np.load(buf) as stored:
        s = PSOState.from_arrays({key: stored[key] for key in stored.files})
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = json.loads(rng_json)
    assert_states_equal(s, full[split])
    while s.k < kf:
        s = step(s, f, lo, hi, kf, rng, "dimension")
        assert_states_equal(s, full[s.k])


def test_to_arrays_types_and_round_trip():
    f, lo, hi, n = small_problem()
    s = run(f, lo, hi, n, 3, np.random.default_rng(0))[-1]
    d = s.to_arrays()
    assert d["k"].shape == () and d["k"].dtype == np.int64 and int(d["k"]) == 3
    assert d["evaluations"].shape == () and d["evaluations"].dtype == np.int64
    assert d["gbest_cost"].shape == () and d["gbest_cost"].dtype == np.float64
    assert float(d["gbest_cost"]) == s.gbest_cost
    r = PSOState.from_arrays(d)
    assert type(r.k) is int and type(r.evaluations) is int and type(r.gbest_cost) is float
    assert_states_equal(r, s)
    d["x"][0, 0] += 1.0  # the dict holds copies, not views of the state
    assert not np.array_equal(d["x"], s.x)


def test_from_arrays_rejects_bad_checkpoints():
    f, lo, hi, n = small_problem()
    d = initialize(f, lo, hi, n, np.random.default_rng(0)).to_arrays()
    with pytest.raises(ValueError, match="missing keys \\['gbest'\\]"):
        PSOState.from_arrays({k: v for k, v in d.items() if k != "gbest"})
    with pytest.raises(ValueError, match="unknown keys \\['extra'\\]"):
        PSOState.from_arrays({**d, "extra": np.zeros(1)})
    with pytest.raises(ValueError, match="pbest_cost must have shape \\(6,\\)"):
        PSOState.from_arrays({**d, "pbest_cost": np.zeros(5)})


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_particles": 1}, "n_particles=1"),
        ({"n_particles": 2.5}, "n_particles must be an integer >= 2, got 2.5"),
        ({"kf": 0}, "kf=0"),
        ({"r_mode": "swarm"}, "r_mode='swarm'"),
        ({"lower": [0.0, 1.0, 0.0]}, "dimension 1 has lower=1.0 >= upper=1.0"),
        ({"upper": [1.0, 1.0, -1.0]}, "dimension 2 has lower=0.0 >= upper=-1.0"),
        ({"upper": [1.0, 1.0]}, "same shape"),
        ({"lower": [0.0, np.nan, 0.0]}, "finite"),
    ],
)
def test_run_rejects_bad_arguments(kwargs, message):
    args = {
        "objective": lambda x: np.zeros(len(x)),
        "lower": [0.0, 0.0, 0.0],
        "upper": [1.0, 1.0, 1.0],
        "n_particles": 4,
        "kf": 3,
        "rng": np.random.default_rng(0),
        "r_mode": "particle",
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=message.replace("(", "\\(").replace(")", "\\)")):
        run(**args)


def test_other_entry_points_validate_too():
    f, lo, hi, n = small_problem()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_particles=1"):
        initialize(f, lo, hi, 1, rng)
    s = initialize(f, lo, hi, n, rng)
    with pytest.raises(ValueError, match="kf=0"):
        step(s, f, lo, hi, 0, rng)
    with pytest.raises(ValueError, match="r_mode='both'"):
        step(s, f, lo, hi, 5, rng, "both")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kf=0"):
        pso_weights(0, 0)
    with pytest.raises(ValueError, match="dimension 0 has lower=1.0 >= upper=1.0"):
        reflect(np.zeros((1, 1)), np.zeros((1, 1)), [1.0], [1.0])
    with pytest.raises(ValueError, match="state.k=2 has already reached kf=2"):
        s2 = step(step(s, f, lo, hi, 2, rng), f, lo, hi, 2, rng)
        step(s2, f, lo, hi, 2, rng)


@pytest.mark.parametrize(
    ("objective", "message"),
    [
        (lambda x: np.zeros((len(x), 1)), "must return shape \\(12,\\)"),
        (lambda x: np.where(np.arange(len(x)) == 3, np.nan, 0.0), "first at row 3"),
    ],
)
def test_objective_breaking_the_contract_is_reported(objective, message):
    _, lo, hi, n = small_problem()
    with pytest.raises(ValueError, match=message):
        initialize(objective, lo, hi, n, np.random.default_rng(0))
