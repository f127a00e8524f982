"""The thesis's published results (Tables 3.1-3.3; docs/reproduction.md), to set beside ours.

Data only: these numbers are never used to compute a result, only printed
next to one, flown as reference gain sets under the user's own cost, and
used as the default gains of quadcopter swarm agents (:data:`FINAL_GAINS`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ThesisRun:
    table: str  # "3.1", "3.2", "3.3"
    particles: int
    steps: int
    gains: tuple[float, ...]  # docs/model.md order
    hours: float  # the thesis's wall time


#: Tables 3.1 (coupled, cost 3.3), 3.2 (decoupled, cost 3.3), 3.3 (coupled, MSE 3.5).
THESIS_RUNS: tuple[ThesisRun, ...] = (
    ThesisRun("3.1", 10, 100, (142.19, 18.33, 11.17, 11.11, 3.14, 2.59, 2.50, 2.33), 2.91),
    ThesisRun("3.1", 100, 10, (116.03, 15.37, 7.17, 15.34, 3.61, 2.28, 2.04, 2.15), 3.25),
    ThesisRun("3.1", 30, 100, (139.8, 16.09, 18.91, 15.15, 2.84, 2.35, 2.42, 2.20), 5.17),
    ThesisRun("3.2", 10, 100, (195.02, 25.04, 10.03, 20.71, 3.81, 1.19, 3.63, 0.93), 11.77),
    ThesisRun("3.2", 100, 10, (1.44, 17.74, 28.67, 15.83, 2.92, 3.73, 1.12, 1.58), 12.18),
    ThesisRun("3.2", 30, 100, (172.6, 15.66, 15.12, 17.31, 2.94, 2.12, 2.41, 0.48), 35.1),
    ThesisRun("3.3", 10, 100, (42.49, 21.36, 14.8, 20.81, 2.91, 3.10, 1.91, 2.51), 1.78),
    ThesisRun("3.3", 100, 10, (13.96, 20.14, 10.95, 28.89, 2.63, 3.08, 1.54, 2.11), 1.53),
    ThesisRun("3.3", 30, 100, (33.04, 22.13, 19.05, 22.23, 3.53, 2.92, 1.81, 2.55), 4.33),
)

#: the thesis's final choice (coupled, N = 30, kf = 100, cost (3.3)): Table 3.1's third row
FINAL_GAINS: tuple[float, ...] = THESIS_RUNS[2].gains

TABLE_TITLES = {
    "3.1": "Table 3.1: coupled responses, cost (3.3)",
    "3.2": "Table 3.2: decoupled responses, cost (3.3)",
    "3.3": "Table 3.3: coupled step, MSE cost (3.5)",
}


def table_of(mode: str, cost_kind: str) -> str | None:
    """Which thesis table a (signals.mode, cost.kind) pair belongs to."""
    if cost_kind == "mse":
        return "3.3" if mode == "coupled" else None
    return {"coupled": "3.1", "decoupled": "3.2"}.get(mode)


def runs_of(table: str) -> list[ThesisRun]:
    return [r for r in THESIS_RUNS if r.table == table]


def match(table: str, particles: int, steps: int) -> ThesisRun | None:
    """The thesis run with the same table, N and kf, if any."""
    for r in runs_of(table):
        if (r.particles, r.steps) == (particles, steps):
            return r
    return None
