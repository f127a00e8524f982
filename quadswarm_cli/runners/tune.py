"""``quadswarm tune``: PSO (or the DE baseline) over the SMC gains, checkpointed every step."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadswarm_cli.config import budget
from quadswarm_cli.config.experiments import TuneConfig, bounds_of, cost_of, setup_of
from quadswarm_cli.errors import ConfigError, ResultFileError
from quadswarm_cli.report import thesis
from quadswarm_cli.results import tune_file
from quadswarm_cli.results.hdf5 import now_iso
from quadswarm_cli.results.outputs import writes_output
from quadswarm_cli.runners.simulate import write_cost, write_responses
from quadswarm_cli.tuning import pso
from quadswarm_cli.tuning.cost import CostSettings, Evaluation, FlightSetup, evaluate

#: on_step(k, kf, best_cost, evaluations, seconds this session)
StepCallback = Callable[[int, int, float, int, float], None]


@dataclass(frozen=True)
class TuneOutcome:
    path: Path
    best_gains: np.ndarray
    best: Evaluation
    elapsed_s: float
    evaluations: int
    simulations: int
    resumed: bool


class _Objective:
    """The batched objective ``(n, 8) -> (n,)``, counting flights."""

    def __init__(self, setup: FlightSetup, cost: CostSettings):
        self.setup, self.cost = setup, cost
        self.simulations = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        ev = evaluate(x, self.setup, self.cost)
        self.simulations += ev.simulations
        return ev.total


def _pso_history(states: list[pso.PSOState], kf: int) -> dict[str, np.ndarray]:
    ks = np.array([s.k for s in states])
    return {
        "positions": np.stack([s.x for s in states]),
        "costs": np.stack([s.cost for s in states]),
        "gbest": np.stack([s.gbest for s in states]),
        "gbest_cost": np.array([s.gbest_cost for s in states]),
        "weights": np.column_stack(pso.pso_weights(ks, kf)),
    }


def _append(history: dict[str, np.ndarray], s: pso.PSOState, kf: int) -> dict[str, np.ndarray]:
    row = _pso_history([s], kf)
    return {k: np.concatenate([history[k], row[k]]) for k in history}


@writes_output("out")
def run_tune(
    cfg: TuneConfig,
    config_yaml: str,
    out: Path,
    *,
    resume: bool = False,
    fresh: bool = False,
    on_step: StepCallback | None = None,
) -> TuneOutcome:
    """Run the tuning described by ``cfg``; ``out`` gets the result, ``out.partial`` the
    checkpoint while running. Same config and seed give the same file (timings aside)."""
    budget.check(cfg)
    if cfg.optimizer == "de":
        if resume:
            raise ConfigError("optimizer: de runs are not checkpointed; run again without "
                              "--resume", path="optimizer")
        return _run_de(cfg, config_yaml, out, on_step)
    setup, cost = setup_of(cfg), cost_of(cfg.cost)
    lower, upper = bounds_of(cfg.bounds)
    n, kf = cfg.pso.particles, cfg.pso.steps
    objective = _Objective(setup, cost)
    partial = tune_file.partial_path(out)
    t0 = time.perf_counter()

    if resume:
        if not partial.exists():
            raise ResultFileError(f"{partial}: no partial run to resume")
        rec = tune_file.read_checkpoint(partial)
        if rec.config_yaml != config_yaml:
            raise ConfigError(
                f"{partial} belongs to another config (its normalised config differs); "
                "refusing to resume. Use the same config and --set overrides, or --fresh.",
            )
        state = pso.PSOState.from_arrays(rec.checkpoint)
        rng = np.random.default_rng()
        rng.bit_generator.state = rec.rng_state
        objective.simulations = rec.simulations
        rec.sessions += 1
        elapsed_before = rec.elapsed_s
    else:
        if partial.exists() and not fresh:
            raise ResultFileError(
                f"{partial}: a partial run of this output exists; continue it with --resume "
                "or discard it with --fresh")
        rng = np.random.default_rng(cfg.seed)
        state = pso.initialize(objective, lower, upper, n, rng)
        rec = tune_file.TuneRecord(
            config_yaml=config_yaml, seed=cfg.seed, optimizer="pso",
            history=_pso_history([state], kf), started=now_iso(), elapsed_s=0.0,
            evaluations=state.evaluations, simulations=objective.simulations,
        )
        elapsed_before = 0.0

    def checkpoint() -> None:
        rec.checkpoint = state.to_arrays()
        rec.rng_state = rng.bit_generator.state
        rec.evaluations = state.evaluations
        rec.simulations = objective.simulations
        rec.elapsed_s = elapsed_before + time.perf_counter() - t0
        tune_file.write(partial, rec, partial=True)

    if not resume:
        checkpoint()
    if on_step:
        on_step(state.k, kf, state.gbest_cost, state.evaluations, time.perf_counter() - t0)
    while state.k < kf:
        state = pso.step(state, objective, lower, upper, kf, rng, cfg.pso.r_mode)
        rec.history = _append(rec.history, state, kf)
        checkpoint()
        if on_step:
            on_step(state.k, kf, state.gbest_cost, state.evaluations, time.perf_counter() - t0)

    return _finish(out, rec, state.gbest, setup, cost, elapsed_before + time.perf_counter() - t0,
                   state.evaluations, objective.simulations, resume, partial)


def _finish(out, rec, best_gains, setup, cost, elapsed, evaluations, simulations, resumed,
            partial: Path | None) -> TuneOutcome:
    best = evaluate(best_gains[None], setup, cost, responses=True)
    # the thesis's gain sets of the matching table, flown under this very config
    table = thesis.table_of(setup.mode, cost.kind)
    refs = thesis.runs_of(table) if table else []
    ref_cost = evaluate(np.array([r.gains for r in refs]), setup, cost).total if refs else None

    def write_best(group) -> None:
        write_cost(group.create_group("cost"), best)
        write_responses(group.create_group("response"), best)
        if refs:
            t = group.file.create_group("thesis")
            t.attrs["table"] = table
            t.create_dataset("gains", data=np.array([r.gains for r in refs]))
            t.create_dataset("cost", data=ref_cost)
            t.create_dataset("particles", data=np.array([r.particles for r in refs]))
            t.create_dataset("steps", data=np.array([r.steps for r in refs]))
            t.create_dataset("hours", data=np.array([r.hours for r in refs]))

    rec.best_gains = np.asarray(best_gains, dtype=np.float64)
    rec.write_best = write_best
    rec.finished = now_iso()
    rec.elapsed_s = elapsed
    rec.evaluations = evaluations
    rec.simulations = simulations
    rec.checkpoint, rec.rng_state = {}, None
    tune_file.write(out, rec, partial=False)
    if partial is not None and partial.exists():
        partial.unlink()
    return TuneOutcome(path=out, best_gains=rec.best_gains, best=best, elapsed_s=elapsed,
                       evaluations=evaluations, simulations=simulations, resumed=resumed)


def de_budget(n: int, kf: int) -> tuple[int, int]:
    """DE population and generations for PSO's budget ``2N + N kf`` cost evaluations."""
    pop = max(5, n)
    generations = max(1, math.ceil((2 * n + n * kf) / pop) - 1)
    return pop, generations


def _run_de(cfg: TuneConfig, config_yaml: str, out: Path,
            on_step: StepCallback | None) -> TuneOutcome:
    """scipy's differential evolution at PSO's evaluation budget, same batched objective."""
    from scipy.optimize import differential_evolution

    setup, cost = setup_of(cfg), cost_of(cfg.cost)
    lower, upper = bounds_of(cfg.bounds)
    objective = _Objective(setup, cost)
    pop, generations = de_budget(cfg.pso.particles, cfg.pso.steps)
    rng = np.random.default_rng(cfg.seed)
    init = lower + rng.random((pop, lower.size)) * (upper - lower)
    started = now_iso()
    t0 = time.perf_counter()
    rows: dict[str, list] = {"positions": [], "costs": [], "gbest": [], "gbest_cost": []}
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
        rows["gbest"].append(best[1].copy())
        rows["gbest_cost"].append(best[0])
        if on_step:
            on_step(len(rows["costs"]) - 1, generations, best[0], evaluations[0],
                    time.perf_counter() - t0)
        return c

    differential_evolution(
        func, list(zip(lower, upper, strict=True)), init=init, maxiter=generations,
        tol=0.0, atol=0.0, polish=False, vectorized=True, updating="deferred", rng=rng,
    )
    history = {k: np.stack([np.asarray(v) for v in rows[k]]) for k in rows}
    rec = tune_file.TuneRecord(
        config_yaml=config_yaml, seed=cfg.seed, optimizer="de", history=history,
        started=started, elapsed_s=0.0, evaluations=evaluations[0],
        simulations=objective.simulations,
    )
    return _finish(out, rec, best[1], setup, cost, time.perf_counter() - t0, evaluations[0],
                   objective.simulations, False, None)
