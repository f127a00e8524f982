"""Which runner a sweep calls for each experiment ``kind``, and how it reads the result.

A kind is added by registering its runner (any ``run(cfg, config_yaml, out) ->
result`` with ``result.elapsed_s``, writing one result file at ``out``)::

    from quadswarm_cli.sweep.registry import register

    register("swarm", run_swarm_task)

The functions must be importable module-level functions (Dask sends them to
the workers by reference).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadswarm_cli.results.outputs import writes_output

#: run(cfg, config_yaml, out, **options) -> outcome (with .elapsed_s); writes ``out``
Runner = Callable[..., Any]
#: can_resume(out, config_yaml) -> True if a readable checkpoint of this config exists
ResumeCheck = Callable[[Path, str], bool]
#: summarize(finished file) -> {metric: value}; "best_cost" goes into runs.csv
Summarizer = Callable[[Path], dict[str, float]]
#: warm_up() -> None: import and load compiled kernels once per worker, before any run
WarmUp = Callable[[], None]
#: estimate(cfg) -> relative cost of a run (longest runs are started first)
Estimate = Callable[[Any], float]


@dataclass(frozen=True)
class RunKind:
    """How a sweep runs one config of a kind.

    Attributes
    ----------
    kind:
        The experiment kind (``cfg.kind``).
    run:
        The runner. If ``can_resume`` is given it also takes ``resume=`` and
        ``fresh=`` keywords (as :func:`run_tune_task`).
    can_resume:
        ``None`` if the runner is not checkpointed.
    summarize:
        The metrics :func:`~quadswarm_cli.sweep.aggregate.aggregate_sweep`
        averages over seeds; ``None``: only the wall time.
    warm_up:
        Run once on every worker before the first run, so that no run's
        ``elapsed_s`` includes loading the compiled kernels.
    estimate:
        A run's relative cost; the sweep starts the longest first (shorter
        tail). ``None``: the sweep file's order.
    """

    kind: str
    run: Runner
    can_resume: ResumeCheck | None = None
    summarize: Summarizer | None = None
    warm_up: WarmUp | None = None
    estimate: Estimate | None = None


RUNNERS: dict[str, RunKind] = {}


def register(kind: str, run: Runner, *, can_resume: ResumeCheck | None = None,
             summarize: Summarizer | None = None, warm_up: WarmUp | None = None,
             estimate: Estimate | None = None) -> RunKind:
    """Make ``kind`` sweepable (replacing an earlier registration)."""
    entry = RunKind(kind=kind, run=run, can_resume=can_resume, summarize=summarize,
                    warm_up=warm_up, estimate=estimate)
    RUNNERS[kind] = entry
    return entry


# --- kind: tune ---------------------------------------------------------------------------

@writes_output("out")
def run_tune_task(cfg: Any, config_yaml: str, out: Path, **options: Any) -> Any:
    """:func:`quadswarm_cli.api.tune` checkpointed in ``out.partial``, saved at ``out``."""
    from quadswarm_cli.api import tune
    from quadswarm_cli.results import partial_path

    result = tune(cfg, checkpoint=partial_path(out), **options)
    result.save(out)
    return result


def tune_can_resume(out: Path, config_yaml: str) -> bool:
    """``out.partial`` exists, is a readable checkpoint, and is of this very config."""
    from quadswarm_cli.results import open_result, partial_path

    partial = partial_path(out)
    if not partial.exists():
        return False
    try:
        rec = open_result(partial, ("tune",), partial_ok=True)
    except Exception:  # unreadable, truncated, foreign: start again (fresh)
        return False
    return rec.config_yaml == config_yaml


def tune_summary(path: Path) -> dict[str, float]:
    """The winner's eight gains and its cost J."""
    from quadswarm_cli.results import read_summary

    return read_summary(path)


def tune_warm_up() -> None:
    """A two-particle, one-step, 10 ms tune run into a temporary file (loads the kernels)."""
    import tempfile

    from quadswarm_cli.config.loader import normalized_yaml, validate

    cfg = validate({"kind": "tune", "pso": {"particles": 2, "steps": 1},
                    "simulation": {"t_f": 0.01, "dt": 0.001}})
    with tempfile.TemporaryDirectory(prefix="quadswarm-warm-") as tmp:
        run_tune_task(cfg, normalized_yaml(cfg), Path(tmp) / "warm.h5")


def tune_estimate(cfg: Any) -> float:
    """Simulated vehicle-steps of a tune run: ``2N + N kf`` evaluations x flights x steps.

    Flights per evaluation: 2 coupled, 8 decoupled (step and sine); half with
    the MSE cost (step only).
    """
    flights = 8 if cfg.signals.mode == "decoupled" else 2
    if cfg.cost.kind == "mse":
        flights //= 2
    n, kf = cfg.pso.particles, cfg.pso.steps
    return (2 * n + n * kf) * flights * cfg.simulation.t_f / cfg.simulation.dt


register("tune", run_tune_task, can_resume=tune_can_resume, summarize=tune_summary,
         warm_up=tune_warm_up, estimate=tune_estimate)


# --- kind: swarm --------------------------------------------------------------------------

@writes_output("out")
def run_swarm_task(cfg: Any, config_yaml: str, out: Path, **options: Any) -> Any:
    """:func:`quadswarm_cli.api.swarm`, saved at ``out``; a swarm run is not checkpointed,
    so ``resume``/``fresh`` are ignored (an interrupted swarm run starts again)."""
    from quadswarm_cli.api import swarm

    result = swarm(cfg)
    result.save(out)
    return result


def swarm_summary(path: Path) -> dict[str, float]:
    """The scalar metrics of a swarm file that a sweep summary averages."""
    from quadswarm_cli.results import read_summary

    return read_summary(path)


register("swarm", run_swarm_task, summarize=swarm_summary)
