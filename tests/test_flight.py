"""Flight core: equilibria, control laws, engines, divergence."""

from __future__ import annotations

import numpy as np
import pytest

from quadswarm_cli.controllers.smc import smc_inputs
from quadswarm_cli.flight import model
from quadswarm_cli.flight.params import make_vehicle
from quadswarm_cli.flight.signals import SignalSpec, reference, reference_table
from quadswarm_cli.flight.simulate import fly, fly_stats

P = make_vehicle()


def _table(mode: str, t_f: float, dt: float = 1e-3) -> np.ndarray:
    return reference_table(mode, SignalSpec(), np.arange(int(round(t_f / dt)) + 1) * dt)


def test_hover_is_an_equilibrium(thesis_gains):
    # at rest at the origin with all references zero: U1 = m g, rotors equal
    state = np.zeros((1, 12))
    ref = np.zeros((1, 4, 3))
    U = np.empty((1, 4))
    smc_inputs(state, ref, thesis_gains[None], 0.0, 0.1, P, U)
    assert U[0, 0] == pytest.approx(P.m * P.g, rel=1e-12)
    np.testing.assert_allclose(U[0, 1:], 0.0, atol=1e-15)
    Ua = np.empty((1, 4))
    Wr = model.rotor_map(U, P, Ua)
    # every rotor at sqrt(m g / (4 Kf)): the residual speed is zero and A Om^2 = U
    w = np.linalg.solve(
        np.array([[P.Kf] * 4, [0, -P.Kf, 0, P.Kf], [P.Kf, 0, -P.Kf, 0],
                  [P.Km, -P.Km, P.Km, -P.Km]]), U[0])
    np.testing.assert_allclose(np.sqrt(w), np.sqrt(P.m * P.g / (4 * P.Kf)), rtol=1e-12)
    assert Wr[0] == pytest.approx(0.0, abs=1e-9)
    d = np.empty((1, 12))
    model.derivative(state, Ua, Wr, P, d)
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    # and a hovering flight stays put (sat law: no chattering at rest)
    r = fly(thesis_gains[None], np.zeros((1, 2001, 4, 3)), [0], P, boundary_layer=0.1)
    np.testing.assert_allclose(r.y, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.u[:, 0, 0], P.m * P.g, rtol=1e-12)


def test_rotor_map_inverts_the_mixer():
    rng = np.random.default_rng(3)
    w = rng.uniform(100.0, 1e5, size=(50, 4))  # Om^2 > 0
    A = np.array([[P.Kf] * 4, [0, -P.Kf, 0, P.Kf], [P.Kf, 0, -P.Kf, 0],
                  [P.Km, -P.Km, P.Km, -P.Km]])
    U = w @ A.T
    Ua = np.empty_like(U)
    Wr = model.rotor_map(U, P, Ua)
    om = np.sqrt(w)
    np.testing.assert_allclose(Wr, -om[:, 0] + om[:, 1] - om[:, 2] + om[:, 3], rtol=1e-9)
    np.testing.assert_allclose(Ua, U, rtol=1e-12)


def test_rotor_limit_saturates_the_applied_inputs():
    om_max = 1.05 * np.sqrt(P.m * P.g / (4 * P.Kf))
    p = make_vehicle(omega_max=om_max)
    U = np.array([[3 * P.m * P.g, 0.05, -0.05, 0.01], [-5.0, 0.0, 0.0, 0.0]])
    Ua = np.empty_like(U)
    model.rotor_map(U, p, Ua)
    assert Ua[0, 0] <= 4 * P.Kf * om_max**2 * (1 + 1e-12)
    assert Ua[0, 0] > P.m * P.g  # still as much as the rotors can give
    np.testing.assert_allclose(Ua[1], 0.0, atol=1e-15)  # rotors cannot push down


def test_reaching_law_holds_away_from_the_surface():
    # s' = c e' + e'' = -k sgn(s): exactly at the instant with ideal actuators,
    # and to O(dt) over one RK4 step with the input held.
    rng = np.random.default_rng(7)
    B = 64
    state = np.zeros((B, 12))
    state[:, [0, 1, 2]] = rng.uniform(-0.5, 0.5, (B, 3))
    state[:, [3, 4, 5]] = rng.uniform(-2, 2, (B, 3))
    state[:, 6:] = rng.uniform(-1, 1, (B, 6))
    gains = np.column_stack([rng.uniform(1, 30, (B, 4)), rng.uniform(0.5, 5, (B, 4))])
    ref = np.zeros((B, 4, 3))
    ref[:, :, 0] = rng.uniform(-1, 1, (B, 4))
    U = np.empty((B, 4))
    Wr = rng.uniform(-50, 50, B)
    smc_inputs(state, ref, gains, Wr, 0.0, P, U)
    d = np.empty((B, 12))
    model.derivative(state, U, Wr, P, d)
    iy = [5, 0, 1, 2]

    def surface(s):
        e = ref[:, :, 0] - s[:, iy]
        de = ref[:, :, 1] - s[:, [i + 6 for i in iy]]
        return gains[:, 4:] * e + de

    s0 = surface(state)
    rates = [i + 6 for i in iy]
    s_dot = gains[:, 4:] * (ref[:, :, 1] - state[:, rates]) - d[:, rates]
    np.testing.assert_allclose(s_dot, -gains[:, :4] * np.sign(s0), rtol=1e-9, atol=1e-9)

    dt = 1e-5
    s1 = state.copy()
    model.rk4_step(s1, U, Wr, P, dt)
    far = np.abs(s0) > 10 * gains[:, :4] * dt  # sgn(s) cannot change within the step
    rate = (surface(s1) - s0) / dt
    np.testing.assert_allclose(rate[far], (-gains[:, :4] * np.sign(s0))[far], atol=1e-2)


def test_position_loop_gives_the_commanded_accelerations():
    rng = np.random.default_rng(11)
    ux, uy, uz = rng.uniform(-3, 3, (3, 100))
    psi = rng.uniform(-np.pi, np.pi, 100)
    phi_d, theta_d, _ = model.position_loop(ux, uy, uz, psi, 0.0, 0.0, P)
    _, _, U1 = model.position_loop(ux, uy, uz, psi, phi_d, theta_d, P)
    state = np.zeros((100, 12))
    state[:, 0], state[:, 1], state[:, 2] = phi_d, theta_d, psi
    Ua = np.zeros((100, 4))
    Ua[:, 0] = U1
    d = np.empty((100, 12))
    model.derivative(state, Ua, 0.0, P, d)
    np.testing.assert_allclose(d[:, 9], ux, atol=1e-9)
    np.testing.assert_allclose(d[:, 10], uy, atol=1e-9)
    np.testing.assert_allclose(d[:, 11], uz, atol=1e-9)


def test_thesis_gains_settle_every_channel_of_the_coupled_step(thesis_gains):
    r = fly(thesis_gains[None], _table("coupled", 10.0)[:1], [0], P)
    assert not r.diverged[0]
    late = r.time >= 5.0
    err = np.abs(r.y[late, 0, :] - 1.0)
    assert err.max() < 0.02, err.max(axis=0)


@pytest.mark.parametrize("law", [0.0, 0.1])
def test_numba_kernel_equals_numpy_reference(law):
    rng = np.random.default_rng(5)
    B = 12
    gains = np.column_stack([rng.uniform(1, 30, (B, 4)), rng.uniform(0.5, 5, (B, 4))])
    gains[:, 0] *= 5
    x0 = np.zeros((B, 12))
    x0[:, :6] = rng.uniform(-0.2, 0.2, (B, 6))
    table = np.concatenate([_table("coupled", 1.0), _table("decoupled", 1.0)])
    group = np.arange(B) % table.shape[0]
    a = fly(gains, table, group, P, x0=x0, boundary_layer=law, engine="numba")
    b = fly(gains, table, group, P, x0=x0, boundary_layer=law, engine="numpy")
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9 * max(1.0, np.abs(b.u).max()))
    for integ in ("euler",):
        a = fly(gains, table, group, P, x0=x0, boundary_layer=0.1, integrator=integ)
        b = fly(gains, table, group, P, x0=x0, boundary_layer=0.1, integrator=integ,
                engine="numpy")
        np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-9)


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_pid_numba_kernel_equals_numpy_reference(integrator):
    # the PID through both engines: the same pointwise law (and its integral state, one
    # per vehicle) compiled on one vehicle and run as numpy on the batch, held equal as
    # the SMC's; started off the origin, both test modes, the clamp active (ki large)
    from quadswarm_cli.controllers import law_of

    rng = np.random.default_rng(6)
    B = 12
    gains = np.column_stack([rng.uniform(10, 100, (B, 4)), rng.uniform(0, 400, (B, 4)),
                             rng.uniform(5, 20, (B, 4))]).reshape(B, 3, 4)
    gains = gains.transpose(0, 2, 1).reshape(B, 12)  # (kp, ki, kd) per channel
    x0 = np.zeros((B, 12))
    x0[:, :6] = rng.uniform(-0.2, 0.2, (B, 6))
    table = np.concatenate([_table("coupled", 1.0), _table("decoupled", 1.0)])
    group = np.arange(B) % table.shape[0]
    law = law_of("pid")
    a = fly(gains, table, group, P, x0=x0, law=law, integrator=integrator)
    b = fly(gains, table, group, P, x0=x0, law=law, integrator=integrator, engine="numpy")
    assert not a.diverged.any()
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9 * max(1.0, np.abs(b.u).max()))
    # the integral state is really carried: without ki the responses differ
    no_i = gains.copy()
    no_i[:, 1::3] = 0.0
    assert np.abs(a.y - fly(no_i, table, group, P, x0=x0, law=law).y).max() > 1e-3


def test_stage_angles_by_angle_addition_are_as_good_as_libm():
    from quadswarm_cli.flight.simulate import SHIFT_MAX, _shifted

    rng = np.random.default_rng(2)
    a = rng.uniform(-np.pi, np.pi, 2000)
    h = rng.uniform(-SHIFT_MAX, SHIFT_MAX, 2000)
    h[:5] = [0.0, SHIFT_MAX, -SHIFT_MAX, 3.0, -40.0]  # the last two: libm
    for ai, hi in zip(a, h, strict=True):
        s, c = _shifted(np.sin(ai), np.cos(ai), hi, ai + hi)
        assert abs(s - np.sin(ai + hi)) <= 4e-16 and abs(c - np.cos(ai + hi)) <= 4e-16


def _kernel_trig(angles: np.ndarray) -> np.ndarray:
    """sin/cos of ``angles`` as the lane kernel computes them (vectorised polynomial, FMA),
    ``(n, 2)``; the angles are laid out three per lane, ``LANES`` lanes a call."""
    from quadswarm_cli.flight.simulate import _ROWS, _S, _TR, LANES, _lane_angle_trig

    L = LANES
    out = np.empty((angles.size, 2))
    W = np.zeros(_ROWS * L)
    for i in range(0, angles.size, 3 * L):
        chunk = angles[i:i + 3 * L]
        x = np.zeros(3 * L)
        x[:chunk.size] = chunk
        W[_S * L:(_S + 3) * L] = x.reshape(L, 3).T.ravel()  # row a, lane j: angle 3j + a
        _lane_angle_trig(W, L)
        tr = W[_TR * L:(_TR + 6) * L].reshape(6, L)  # rows sin a0, cos a0, sin a1, ...
        out[i:i + chunk.size, 0] = tr[0::2].T.ravel()[:chunk.size]
        out[i:i + chunk.size, 1] = tr[1::2].T.ravel()[:chunk.size]
    return out


@pytest.mark.parametrize("bound", [0.5 * np.pi, np.pi, 100.0, 1.0e6])
def test_the_kernels_polynomial_sincos_is_within_1e_15_of_libm(bound):
    # attitude angles: |phi|, |theta| < pi/2 (past it the vehicle has flipped), psi any
    # value up to the divergence limit 1e6; the quadrant boundaries and 0 included
    from quadswarm_cli.flight.simulate import _poly_trig
    from quadswarm_cli.flight.trig import SINCOS_LIMIT

    assert bound <= SINCOS_LIMIT
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-bound, bound, 30_000),
                        np.arange(-8, 9) * 0.25 * np.pi, [0.0, bound, -bound]])
    x = x[np.abs(x) <= bound]
    sc = _kernel_trig(x)
    assert np.abs(sc[:, 0] - np.sin(x)).max() < 1e-15
    assert np.abs(sc[:, 1] - np.cos(x)).max() < 1e-15
    # the one-vehicle loop's scalar call gives the same bits as the lanes
    for xi, (s, c) in zip(x[:300:3], sc[:300:3], strict=True):
        t = _poly_trig(np.array([xi, 0.0, 0.0]))
        assert (t[0], t[1]) == (s, c)


def test_the_kernels_log_is_within_1e_15_relative_of_numpy():
    # Box-Muller's log of u1 in [2^-53, 1] (and down to LOG_MIN), compiled with the noise
    # block's fused multiply-adds; the scaling ladder's and the reduction's edges included
    import numba

    from quadswarm_cli.flight.simulate import _FMA, _log
    from quadswarm_cli.flight.trig import LOG_MIN

    @numba.njit(fastmath=_FMA)
    def logs(x, out):
        for i in range(x.size):
            out[i] = _log(x[i])

    rng = np.random.default_rng(4)
    edges = [2.0 ** -e for e in range(128)]
    x = np.concatenate([rng.uniform(0.0, 1.0, 50_000), 2.0 ** -rng.uniform(0, 127, 50_000),
                        1.0 - rng.uniform(0.0, 1e-9, 1000), edges,
                        [np.sqrt(0.5), np.nextafter(np.sqrt(0.5), 0.0), np.nextafter(1.0, 0.0)]])
    x = x[x >= LOG_MIN]
    got = np.empty_like(x)
    logs(x, got)
    assert got[x == 1.0].tolist() == [0.0] * int((x == 1.0).sum())
    ref = np.log(x)
    keep = ref != 0.0
    assert (np.abs(got - ref)[keep] / np.abs(ref[keep])).max() < 1e-15
    # a wrong ln 2 split or a missing series term would show here, past a rounding
    assert np.abs(got - ref).max() < 1e-15 * np.abs(ref).max()


def test_the_kernels_sincos_falls_back_to_libm_past_its_range_and_for_nan():
    x = np.array([2.0e6, -3.0e7, 1.0e300, np.nan, np.inf, -np.inf])
    sc = _kernel_trig(x)
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(sc[:, 0], np.sin(x))
        np.testing.assert_array_equal(sc[:, 1], np.cos(x))


def test_batched_equals_one_at_a_time(thesis_gains):
    table = _table("coupled", 1.0)
    gains = thesis_gains[None] * np.array([[1.0], [0.5], [1.5]])
    batch = fly(gains, table, [0, 1, 0], P)
    for b in range(3):
        one = fly(gains[b:b + 1], table, [[0, 1, 0][b]], P)
        np.testing.assert_array_equal(one.y[:, 0], batch.y[:, b])


def test_lane_blocks_equal_one_vehicle_at_a_time(thesis_gains):
    # the kernel flies blocks of LANES vehicles: a partial last block, a vehicle whose RK
    # stage increments pass SHIFT_MAX (its step is taken again the one-vehicle way) and
    # one that diverges give, to the bit, what each vehicle alone gives (a block of one)
    from quadswarm_cli.flight.simulate import LANES, SHIFT_MAX

    B = 2 * LANES + 3
    gains = thesis_gains[None] * np.linspace(0.5, 1.5, B)[:, None]
    x0 = np.zeros((B, 12))
    x0[3, 8] = 3.0 * SHIFT_MAX / 1e-3  # psi' past SHIFT_MAX / (dt / 2): libm stages
    x0[LANES + 1, 0], x0[LANES + 1, 6] = 1.5, 20.0  # flips
    table = np.concatenate([_table("coupled", 0.3), _table("decoupled", 0.3)])
    group = np.arange(B) % 2
    batch = fly(gains, table, group, P, x0=x0)
    assert batch.diverged[LANES + 1] and batch.diverged.sum() == 1
    assert abs(batch.y[0, 3, 3] - batch.y[1, 3, 3]) > 2.0 * SHIFT_MAX  # psi moved fast
    ref = fly(gains[3:4], table, group[3:4], P, x0=x0[3:4], engine="numpy")
    np.testing.assert_allclose(batch.y[:, 3], ref.y[:, 0], rtol=0, atol=1e-9)
    stats, _ = fly_stats(gains, table, group, P, x0=x0, steady_rate=0.01, steady_hold=0.1,
                         rise_fraction=0.632)
    for b in (0, 3, LANES - 1, LANES + 1, B - 1):
        one = fly(gains[b:b + 1], table, group[b:b + 1], P, x0=x0[b:b + 1])
        np.testing.assert_array_equal(one.y[:, 0], batch.y[:, b])
        np.testing.assert_array_equal(one.u[:, 0], batch.u[:, b])
        assert one.diverged_step[0] == batch.diverged_step[b]
        s1, _ = fly_stats(gains[b:b + 1], table, group[b:b + 1], P, x0=x0[b:b + 1],
                          steady_rate=0.01, steady_hold=0.1, rise_fraction=0.632)
        for name in ("abs_error", "sq_error", "abs_input", "y_ss", "k_ss", "k_rise"):
            np.testing.assert_array_equal(getattr(s1, name)[0], getattr(stats, name)[b])


def test_divergence_is_flagged_and_held_finite(thesis_gains):
    # a vehicle started upside-down-ish with a huge step cannot be held: it flips
    x0 = np.zeros((2, 12))
    x0[0, 0] = 1.5
    x0[0, 6] = 20.0
    r = fly(np.tile(thesis_gains, (2, 1)), _table("coupled", 2.0)[:1], [0], P, x0=x0)
    assert r.diverged[0] and not r.diverged[1]
    assert np.all(np.isfinite(r.y)) and np.all(np.isfinite(r.u))
    k = r.diverged_step[0]
    np.testing.assert_array_equal(r.y[k:, 0], np.broadcast_to(r.y[k, 0], r.y[k:, 0].shape))
    np.testing.assert_array_equal(r.u[k:, 0], 0.0)


def test_sine_reference_has_analytic_derivatives():
    t = np.linspace(0, 10, 100_001)
    spec = SignalSpec(sine_amplitude=0.7, sine_omega=1.3)
    ref = reference("sine", np.array([True, False, True, True]), spec, t)
    np.testing.assert_allclose(ref[:, 0, 0], 0.7 * np.sin(1.3 * t))
    np.testing.assert_allclose(ref[:, 1, :], 0.0)
    num = np.gradient(ref[:, 2, 0], t)
    np.testing.assert_allclose(num[1:-1], ref[1:-1, 2, 1], atol=1e-6)
    num2 = np.gradient(ref[:, 3, 1], t)
    np.testing.assert_allclose(num2[1:-1], ref[1:-1, 3, 2], atol=1e-6)
