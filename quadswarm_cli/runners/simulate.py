"""``quadswarm simulate``: one gain set through the step and sine tests, to HDF5."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadswarm_cli.config import budget
from quadswarm_cli.config.experiments import SimulateConfig, cost_of, setup_of
from quadswarm_cli.results.hdf5 import atomic_h5, write_header, write_response
from quadswarm_cli.results.outputs import writes_output
from quadswarm_cli.tuning.cost import Evaluation, evaluate


@dataclass(frozen=True)
class SimulateOutcome:
    evaluation: Evaluation
    path: Path
    elapsed_s: float


def write_cost(group, ev: Evaluation, j: int = 0) -> None:
    """Attributes of a ``/cost`` group: ``total``, ``diverged``, and ``<term>_<channel>``
    (weighted; the unweighted value as ``raw_<term>_<channel>``)."""
    from quadswarm_cli.flight.params import CHANNELS

    group.attrs["total"] = float(ev.total[j])
    group.attrs["diverged"] = bool(ev.diverged[j])
    for term, values in ev.weighted.items():
        for c, ch in enumerate(CHANNELS):
            group.attrs[f"{term}_{ch}"] = float(values[j, c])
            group.attrs[f"raw_{term}_{ch}"] = float(ev.terms[term][j, c])
    group.attrs["settled"] = np.asarray(ev.settled[j], dtype=bool)


def write_responses(group, ev: Evaluation, j: int = 0) -> None:
    """``<group>/{step,sine}/{time,y,u,y_d}`` of gain set j."""
    for test, (time_, y, u, yd) in ev.responses.items():
        write_response(group.create_group(test), time_, y[:, j], u[:, j], yd[:, 0])


@writes_output("out")
def run_simulate(cfg: SimulateConfig, config_yaml: str, out: Path) -> SimulateOutcome:
    """Fly ``cfg.gains``, write ``out`` atomically, return the evaluation."""
    budget.check(cfg)
    t0 = time.perf_counter()
    gains = np.array(cfg.gains.as_tuple())[None]
    ev = evaluate(gains, setup_of(cfg), cost_of(cfg.cost), responses=True)
    elapsed = time.perf_counter() - t0
    with atomic_h5(out) as f:
        write_header(f, "simulate", config_yaml, elapsed_s=elapsed)
        write_responses(f.create_group("response"), ev)
        write_cost(f.create_group("cost"), ev)
    return SimulateOutcome(evaluation=ev, path=out, elapsed_s=elapsed)
