"""Tune result files and their checkpoints (``<out>.partial``).

Layout (README, *HDF5 result files*): root attributes ``kind = "tune"``,
``config``, ``seed``, ``quadswarm_version``, ``started``, ``finished``,
``elapsed_s``, ``evaluations``, ``simulations``, ``optimizer``, ``partial``;
``/<optimizer>/positions (K, N, 8)``, ``costs (K, N)``, ``gbest (K, 8)``,
``gbest_cost (K,)``, and for PSO ``weights (K, 3)`` = [W, P, G];
``/best/gains (8,)`` (attribute ``names``), ``/best/cost`` attributes,
``/best/response/{step,sine}/{time,y,u,y_d}``. A partial file has the history so
far plus ``/checkpoint`` (optimizer state and the RNG state) and no ``/best``.

Every write goes through :func:`atomic_h5`, so a kill at any moment leaves the
previous complete checkpoint in place.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadswarm_cli.flight.params import GAIN_NAMES
from quadswarm_cli.results.hdf5 import atomic_h5, open_result, write_header

HISTORY = ("positions", "costs", "gbest", "gbest_cost", "weights")


@dataclass
class TuneRecord:
    """Everything a tune file holds, as plain arrays (``K`` = steps recorded)."""

    config_yaml: str
    seed: int
    optimizer: str
    history: dict[str, np.ndarray]
    started: str
    elapsed_s: float
    evaluations: int
    simulations: int
    sessions: int = 1
    checkpoint: dict[str, np.ndarray] = field(default_factory=dict)
    rng_state: dict[str, Any] | None = None
    finished: str | None = None
    best_gains: np.ndarray | None = None
    best_cost: dict[str, Any] = field(default_factory=dict)
    write_best: Any = None  # callable(group) writing /best/response


def partial_path(out: Path) -> Path:
    """The checkpoint beside a result file."""
    return out.with_name(out.name + ".partial")


def write(path: Path, rec: TuneRecord, partial: bool) -> None:
    """Write a complete tune file (or checkpoint) atomically."""
    with atomic_h5(path) as f:
        write_header(
            f, "tune", rec.config_yaml, seed=rec.seed, optimizer=rec.optimizer,
            started=rec.started, elapsed_s=rec.elapsed_s, evaluations=rec.evaluations,
            simulations=rec.simulations, sessions=rec.sessions, partial=partial,
        )
        if rec.finished:
            f.attrs["finished"] = rec.finished
        g = f.create_group(rec.optimizer)
        for name, data in rec.history.items():
            g.create_dataset(name, data=data)
        g["positions"].attrs["columns"] = ", ".join(GAIN_NAMES)
        g["gbest"].attrs["columns"] = ", ".join(GAIN_NAMES)
        if "weights" in g:
            g["weights"].attrs["columns"] = "W, P, G"
        if partial:
            c = f.create_group("checkpoint")
            for name, data in rec.checkpoint.items():
                c.create_dataset(name, data=data)
            c.attrs["rng_state"] = json.dumps(rec.rng_state)
        if rec.best_gains is not None:
            b = f.create_group("best")
            b.create_dataset("gains", data=rec.best_gains)
            b["gains"].attrs["names"] = list(GAIN_NAMES)
            if rec.write_best is not None:
                rec.write_best(b)


def read_checkpoint(path: Path) -> TuneRecord:
    """Read a ``.partial`` checkpoint back (for ``--resume``), checked for consistency.

    Before anything resumes from it, the file must hold every attribute and
    dataset a checkpoint has, with consistent shapes (``K`` rows of ``N``
    particles in 8 dimensions, ``N`` = the config's ``pso.particles``); the step
    counter must match the history (``k = K - 1 <= kf``, ``evaluations = 2N + kN``)
    and the history's last row the saved swarm; every number must be finite; the
    RNG state must be one numpy's PCG64 accepts. Anything else raises
    :class:`ResultFileError` (exit 2) naming the attribute or dataset, and the
    file is left as it is.
    """
    with open_result(path, ("tune",), partial_ok=True) as f:
        try:
            rec = _read_record(f)
        except _Damaged as exc:
            raise _damaged(path, str(exc)) from None
    problem = checkpoint_problem(rec)
    if problem:
        raise _damaged(path, problem)
    return rec


class _Damaged(Exception):
    pass


def _damaged(path: Path, problem: str):
    from quadswarm_cli.errors import ResultFileError, clip

    return ResultFileError(f"{path}: cannot resume: the checkpoint is damaged: {clip(problem)}. "
                           "Discard it and start again with --fresh.")


_ROOT_ATTRS = ("config", "seed", "optimizer", "started", "elapsed_s", "evaluations",
               "simulations", "sessions")
_STATE = ("k", "x", "v", "cost", "pbest", "pbest_cost", "gbest", "gbest_cost", "evaluations")


def _read_record(f) -> TuneRecord:
    for name in _ROOT_ATTRS:
        if name not in f.attrs:
            raise _Damaged(f"root attribute {name!r} is missing")
    opt = str(f.attrs["optimizer"])
    if opt != "pso":
        raise _Damaged(f"optimizer {opt!r}: only pso runs are checkpointed")
    for group, names in ((opt, HISTORY), ("checkpoint", _STATE)):
        if group not in f:
            raise _Damaged(f"group /{group} is missing")
        have = set(f[group])
        missing, extra = sorted(set(names) - have), sorted(have - set(names))
        if missing or extra:
            raise _Damaged(f"/{group}: missing datasets {missing}, unexpected {extra}")
    if "rng_state" not in f["checkpoint"].attrs:
        raise _Damaged("/checkpoint attribute 'rng_state' is missing")
    try:
        rng_state = json.loads(f["checkpoint"].attrs["rng_state"])
        return TuneRecord(
            config_yaml=str(f.attrs["config"]),
            seed=int(f.attrs["seed"]),
            optimizer=opt,
            history={k: f[opt][k][...] for k in HISTORY},
            started=str(f.attrs["started"]),
            elapsed_s=float(f.attrs["elapsed_s"]),
            evaluations=int(f.attrs["evaluations"]),
            simulations=int(f.attrs["simulations"]),
            sessions=int(f.attrs["sessions"]),
            checkpoint={k: f["checkpoint"][k][...] for k in _STATE},
            rng_state=rng_state,
        )
    except (ValueError, TypeError, OSError) as exc:
        raise _Damaged(f"unreadable value ({exc})") from None


def checkpoint_problem(rec: TuneRecord) -> str | None:
    """What is inconsistent in a checkpoint record, or None (see :func:`read_checkpoint`)."""
    import yaml

    from quadswarm_cli.tuning.pso import PSOState

    h, c = rec.history, rec.checkpoint
    try:
        state = PSOState.from_arrays(c)
    except ValueError as exc:
        return f"/checkpoint: {exc}"
    n, dim = state.x.shape
    rows = h["positions"].shape[0] if h["positions"].ndim == 3 else -1
    shapes = {"positions": (rows, n, dim), "costs": (rows, n), "gbest": (rows, dim),
              "gbest_cost": (rows,), "weights": (rows, 3)}
    for name, shape in shapes.items():
        if h[name].shape != shape:
            return f"/pso/{name} has shape {h[name].shape}, expected {shape}"
    for group, arrays in (("pso", h), ("checkpoint", c)):
        for name, a in arrays.items():
            if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
                return f"/{group}/{name} holds values that are not finite numbers"
    if dim != len(GAIN_NAMES):
        return f"/checkpoint/x has {dim} dimensions, expected {len(GAIN_NAMES)} gains"
    try:
        pso_cfg = (yaml.safe_load(rec.config_yaml) or {}).get("pso", {})
        particles, kf = int(pso_cfg["particles"]), int(pso_cfg["steps"])
    except (yaml.YAMLError, AttributeError, KeyError, TypeError, ValueError):
        return "root attribute 'config' is not a tune config with pso.particles and pso.steps"
    if n != particles:
        return f"/checkpoint/x has {n} particles, the config's pso.particles is {particles}"
    if state.k != rows - 1 or not 0 <= state.k <= kf:
        return (f"/checkpoint/k = {state.k} does not match the history's {rows} rows "
                f"(k must be rows - 1, at most pso.steps = {kf})")
    if state.evaluations != 2 * n + n * state.k or rec.evaluations != state.evaluations:
        return (f"/checkpoint/evaluations = {state.evaluations} (root attribute "
                f"{rec.evaluations}), expected 2N + kN = {2 * n + n * state.k}")
    last = {"positions": state.x, "costs": state.cost, "gbest": state.gbest,
            "gbest_cost": np.asarray(state.gbest_cost)}
    for name, value in last.items():
        if not np.array_equal(h[name][-1], value):
            return f"the last row of /pso/{name} differs from the saved swarm (/checkpoint)"
    try:
        rng = np.random.default_rng()
        if not isinstance(rec.rng_state, dict) or \
                rec.rng_state.get("bit_generator") != type(rng.bit_generator).__name__:
            raise ValueError("not a PCG64 state")
        rng.bit_generator.state = rec.rng_state
    except (ValueError, TypeError, KeyError) as exc:
        return f"/checkpoint attribute 'rng_state' is not a valid RNG state ({exc})"
    return None
