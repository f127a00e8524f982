"""``kind: tune``: PSO (or the DE baseline) over the SMC gains, in memory, optionally
checkpointed every step."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from quadswarm_cli.config import budget
from quadswarm_cli.config.experiments import TuneConfig, bounds_of, cost_of, flight_setup_of
from quadswarm_cli.config.loader import normalized_yaml
from quadswarm_cli.errors import ConfigError, ResultFileError, clip
from quadswarm_cli.flight.params import GAIN_NAMES
from quadswarm_cli.results import (
    Cost,
    History,
    ThesisComparison,
    TuneResult,
    new_result_fields,
    now_iso,
    open_result,
)
from quadswarm_cli.results.types import responses_of
from quadswarm_cli.tuning import pso, thesis
from quadswarm_cli.tuning.cost import CostSettings, FlightSetup, evaluate

#: progress(k, kf, best_cost, evaluations, seconds this session)
StepCallback = Callable[[int, int, float, int, float], None]


class _Objective:
    """The batched objective ``(n, 8) -> (n,)``, counting flights."""

    def __init__(self, setup: FlightSetup, cost: CostSettings):
        self.setup, self.cost = setup, cost
        self.simulations = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        ev = evaluate(x, self.setup, self.cost)
        self.simulations += ev.simulations
        return ev.total


def _pso_rows(s: pso.PSOState, kf: int) -> History:
    w = np.column_stack(pso.pso_weights(np.array([s.k]), kf))
    return History(s.x[None].copy(), s.cost[None].copy(), s.gbest[None].copy(),
                   np.array([s.gbest_cost]), w)


def tune(
    cfg: TuneConfig,
    *,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    fresh: bool = False,
    progress: StepCallback | None = None,
) -> TuneResult:
    """Run the tuning described by ``cfg`` and return its result (nothing is written
    unless ``checkpoint`` is given).

    Parameters
    ----------
    checkpoint:
        A file rewritten atomically after every PSO step with the whole state
        (history, swarm, RNG state), from which ``resume=True`` continues. It
        is left in place when the run ends; ``TuneResult.save`` removes it once
        the result file is written. An existing checkpoint is an error unless
        ``resume`` or ``fresh`` (start again over it) is given.
    progress:
        Called after the initialisation and every step.

    Same config and seed give the same result, timings aside, with or without
    interruptions.
    """
    budget.check(cfg)
    if cfg.optimizer == "de":
        if resume:
            raise ConfigError("optimizer: de runs are not checkpointed; run again without "
                              "--resume", path="optimizer")
        return _tune_de(cfg, progress)
    setup, cost = flight_setup_of(cfg), cost_of(cfg.cost)
    lower, upper = bounds_of(cfg.bounds)
    n, kf = cfg.pso.particles, cfg.pso.steps
    config_yaml = normalized_yaml(cfg)
    objective = _Objective(setup, cost)
    ckpt = None if checkpoint is None else Path(checkpoint)
    t0 = time.perf_counter()

    if resume:
        if ckpt is None or not ckpt.exists():
            raise ResultFileError(f"{ckpt}: no partial run to resume")
        try:
            rec = open_result(ckpt, ("tune",), partial_ok=True)
        except ResultFileError as exc:
            raise ResultFileError(f"cannot resume: the checkpoint is damaged: {exc}. Discard "
                                  "it and start again with --fresh.") from None
        if not isinstance(rec, TuneResult) or rec.config_yaml != config_yaml:
            raise ConfigError(
                f"{ckpt} belongs to another config (its normalised config differs); "
                "refusing to resume. Use the same config and --set overrides, or --fresh.")
        problem = checkpoint_problem(rec, n, kf)
        if problem:
            raise ResultFileError(f"{ckpt}: cannot resume: the checkpoint is damaged: "
                                  f"{clip(problem)}. Discard it and start again with --fresh.")
        state = pso.PSOState.from_arrays(rec.checkpoint)
        rng = np.random.default_rng()
        rng.bit_generator.state = rec.rng_state
        objective.simulations = rec.simulations
        rec.sessions += 1
        elapsed_before = rec.elapsed_s
    else:
        if ckpt is not None and ckpt.exists() and not fresh:
            raise ResultFileError(
                f"{ckpt}: a partial run of this output exists; continue it with --resume "
                "or discard it with --fresh")
        rng = np.random.default_rng(cfg.seed)
        state = pso.initialize(objective, lower, upper, n, rng)
        rec = TuneResult(config_yaml=config_yaml, **new_result_fields(), seed=cfg.seed,
                         optimizer="pso", history=_pso_rows(state, kf), started=now_iso(),
                         partial=True)
        elapsed_before = 0.0

    def save_checkpoint() -> None:
        rec.checkpoint = state.to_arrays()
        rec.rng_state = rng.bit_generator.state
        rec.evaluations = state.evaluations
        rec.simulations = objective.simulations
        rec.elapsed_s = elapsed_before + time.perf_counter() - t0
        if ckpt is not None:
            rec.save(ckpt)

    if not resume:
        save_checkpoint()
    if progress:
        progress(state.k, kf, state.gbest_cost, state.evaluations, time.perf_counter() - t0)
    while state.k < kf:
        state = pso.step(state, objective, lower, upper, kf, rng, cfg.pso.r_mode)
        rec.history = rec.history.append(_pso_rows(state, kf))
        save_checkpoint()
        if progress:
            progress(state.k, kf, state.gbest_cost, state.evaluations,
                     time.perf_counter() - t0)
    rec.evaluations, rec.simulations = state.evaluations, objective.simulations
    return _finish(rec, state.gbest, setup, cost, elapsed_before + time.perf_counter() - t0,
                   ckpt)


def checkpoint_problem(rec: TuneResult, particles: int, kf: int) -> str | None:
    """What is inconsistent in a PSO checkpoint, or ``None``.

    Before a run resumes, the checkpoint must be partial and hold the swarm's state
    and a generator state; the history must have ``K`` rows of ``N = particles``
    members in 8 dimensions, with ``k = K - 1 <= kf`` and ``evaluations = 2N + kN``,
    its last row equal to the saved swarm, and only finite numbers; the RNG state
    must be one numpy's PCG64 accepts.
    """
    if not rec.partial or not rec.checkpoint or rec.rng_state is None or rec.history is None:
        return "no checkpoint in this file (not partial, or no /checkpoint)"
    if rec.optimizer != "pso":
        return f"optimizer {rec.optimizer!r}: only pso runs are checkpointed"
    try:
        state = pso.PSOState.from_arrays(rec.checkpoint)
    except ValueError as exc:
        return f"/checkpoint: {exc}"
    h = rec.history
    n, dim = state.x.shape
    rows = h.costs.shape[0] if h.costs.ndim == 2 else -1
    shapes = {"positions": (h.positions, (rows, n, dim)), "costs": (h.costs, (rows, n)),
              "best": (h.best, (rows, dim)), "best_cost": (h.best_cost, (rows,)),
              "weights": (h.weights, (rows, 3))}
    for name, (a, shape) in shapes.items():
        if a is None or a.shape != shape:
            return f"/history/{name} has shape {None if a is None else a.shape}, " \
                   f"expected {shape}"
    arrays = {**{f"/history/{k}": v[0] for k, v in shapes.items()},
              **{f"/checkpoint/{k}": v for k, v in rec.checkpoint.items()}}
    for name, a in arrays.items():
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
            return f"{name} holds values that are not finite numbers"
    if dim != len(GAIN_NAMES):
        return f"/checkpoint/x has {dim} dimensions, expected {len(GAIN_NAMES)} gains"
    if n != particles:
        return f"/checkpoint/x has {n} particles, the config's pso.particles is {particles}"
    if state.k != rows - 1 or not 0 <= state.k <= kf:
        return (f"/checkpoint/k = {state.k} does not match the history's {rows} rows "
                f"(k must be rows - 1, at most pso.steps = {kf})")
    if state.evaluations != 2 * n + n * state.k or rec.evaluations != state.evaluations:
        return (f"/checkpoint/evaluations = {state.evaluations} (root attribute "
                f"{rec.evaluations}), expected 2N + kN = {2 * n + n * state.k}")
    last = {"positions": state.x, "costs": state.cost, "best": state.gbest,
            "best_cost": np.asarray(state.gbest_cost)}
    for name, value in last.items():
        if not np.array_equal(shapes[name][0][-1], value):
            return f"the last row of /history/{name} differs from the saved swarm"
    try:
        rng = np.random.default_rng()
        if not isinstance(rec.rng_state, dict) or \
                rec.rng_state.get("bit_generator") != type(rng.bit_generator).__name__:
            raise ValueError("not a PCG64 state")
        rng.bit_generator.state = rec.rng_state
    except (ValueError, TypeError, KeyError) as exc:
        return f"/checkpoint attribute 'rng_state' is not a valid RNG state ({exc})"
    return None


def _finish(rec: TuneResult, best_gains: np.ndarray, setup: FlightSetup, cost: CostSettings,
            elapsed: float, ckpt: Path | None) -> TuneResult:
    """The finished result: the winner flown with responses, and the thesis's gain sets of
    the matching table flown under this very config."""
    best = evaluate(best_gains[None], setup, cost, responses=True)
    table = thesis.table_of(setup.mode, cost.kind)
    refs = thesis.runs_of(table) if table else []
    comparison = None
    if refs:
        gains = np.array([r.gains for r in refs])
        comparison = ThesisComparison(
            table=table, gains=gains, cost=evaluate(gains, setup, cost).total,
            particles=np.array([r.particles for r in refs]),
            steps=np.array([r.steps for r in refs]), hours=np.array([r.hours for r in refs]))
    member_cost = None if best.member_total is None else best.member_total[0]
    return replace(rec, best_gains=np.asarray(best_gains, dtype=np.float64),
                   best_cost=Cost.from_evaluation(best), best_response=responses_of(best),
                   ensemble=setup.ensemble, member_cost=member_cost,
                   thesis=comparison, finished=now_iso(), elapsed_s=elapsed, partial=False,
                   checkpoint={}, rng_state=None, checkpoint_path=ckpt)


def de_budget(n: int, kf: int) -> tuple[int, int]:
    """DE population and generations for PSO's budget ``2N + N kf`` cost evaluations."""
    pop = max(5, n)
    generations = max(1, math.ceil((2 * n + n * kf) / pop) - 1)
    return pop, generations


def _tune_de(cfg: TuneConfig, progress: StepCallback | None) -> TuneResult:
    """scipy's differential evolution at PSO's evaluation budget, same batched objective."""
    from scipy.optimize import differential_evolution

    setup, cost = flight_setup_of(cfg), cost_of(cfg.cost)
    lower, upper = bounds_of(cfg.bounds)
    objective = _Objective(setup, cost)
    pop, generations = de_budget(cfg.pso.particles, cfg.pso.steps)
    rng = np.random.default_rng(cfg.seed)
    init = lower + rng.random((pop, lower.size)) * (upper - lower)
    started = now_iso()
    t0 = time.perf_counter()
    rows: dict[str, list] = {"positions": [], "costs": [], "best": [], "best_cost": []}
    best = [np.inf, None]
    evaluations = [0]

    def func(x: np.ndarray) -> np.ndarray:  # vectorized: x (8, S) -> (S,)
        xs = np.ascontiguousarray(x.T)
        c = objective(xs)
        evaluations[0] += xs.shape[0]
        j = int(np.argmin(c))
        if c[j] < best[0]:
            best[0], best[1] = float(c[j]), xs[j].copy()
        rows["positions"].append(xs)
        rows["costs"].append(c)
        rows["best"].append(best[1].copy())
        rows["best_cost"].append(best[0])
        if progress:
            progress(len(rows["costs"]) - 1, generations, best[0], evaluations[0],
                     time.perf_counter() - t0)
        return c

    differential_evolution(
        func, list(zip(lower, upper, strict=True)), init=init, maxiter=generations,
        tol=0.0, atol=0.0, polish=False, vectorized=True, updating="deferred", rng=rng,
    )
    history = History(*(np.stack([np.asarray(v) for v in rows[k]])
                        for k in ("positions", "costs", "best", "best_cost")))
    rec = TuneResult(config_yaml=normalized_yaml(cfg), **new_result_fields(), seed=cfg.seed,
                     optimizer="de", history=history, started=started,
                     evaluations=evaluations[0], simulations=objective.simulations)
    return _finish(rec, best[1], setup, cost, time.perf_counter() - t0, None)
