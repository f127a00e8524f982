"""Per-configuration statistics of a sweep over its seeds (for ``quadswarm tables``).

Reads ``runs.csv`` and the finished result files of a sweep directory only.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadswarm_cli.errors import ResultFileError
from quadswarm_cli.results.outputs import write_file
from quadswarm_cli.sweep import files
from quadswarm_cli.sweep.index import INDEX_NAME, read_index
from quadswarm_cli.sweep.registry import RUNNERS
from quadswarm_cli.sweep.spec import overrides_label

SUMMARY_STEM = "sweep_summary"


@dataclass(frozen=True)
class SummaryRow:
    """One configuration (overrides without the seed) of a sweep.

    ``mean`` and ``std`` map each metric (for tune: the eight gains in
    docs/model.md order, ``best_cost``; for every kind: ``elapsed_s``, the wall
    time of a run in s) to its mean and sample standard deviation (ddof = 1;
    NaN with one seed) over the finished seeds.
    """

    overrides: dict[str, Any]
    seeds: tuple[int | None, ...]
    failed: int
    mean: dict[str, float]
    std: dict[str, float]

    @property
    def n_seeds(self) -> int:
        return len(self.seeds)

    @property
    def label(self) -> str:
        return overrides_label(self.overrides)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (for ``--json``)."""
        return {"configuration": self.label, "overrides": self.overrides,
                "seeds": list(self.seeds), "failed": self.failed, "mean": self.mean,
                "std": self.std}


def aggregate_sweep(sweep_dir: Path) -> list[SummaryRow]:
    """Mean and standard deviation over seeds of every metric, per configuration.

    Configurations are in ``runs.csv`` order; one with no finished run is
    left out. Raises :class:`ResultFileError` if there is no ``runs.csv``.
    """
    index = sweep_dir / INDEX_NAME
    if not index.is_file():
        raise ResultFileError(f"{index}: no such file (not a sweep directory)")
    groups: dict[str, list[tuple[int | None, dict[str, float]]]] = {}
    failed: dict[str, int] = {}
    for row in read_index(index):
        groups.setdefault(row.overrides, [])
        failed.setdefault(row.overrides, 0)
        if row.status == "failed":
            failed[row.overrides] += 1
        if row.status != "done":
            continue
        path = files.final_path(sweep_dir, row.hash)
        try:
            kind, elapsed, _ = files.root_facts(path)
            entry = RUNNERS.get(kind)
            metrics = entry.summarize(path) if entry and entry.summarize else {}
        except ResultFileError:
            continue  # listed as done but gone or damaged: the next sweep run redoes it
        groups[row.overrides].append((row.seed, {**metrics, "elapsed_s": elapsed}))
    out = []
    for key, runs in groups.items():
        if not runs:
            continue
        names = list(runs[0][1])
        values = {n: np.array([m.get(n, np.nan) for _, m in runs], dtype=float)
                  for n in names}
        out.append(SummaryRow(
            overrides=json.loads(key),
            seeds=tuple(s for s, _ in runs),
            failed=failed[key],
            mean={n: float(np.mean(v)) for n, v in values.items()},
            std={n: float(np.std(v, ddof=1)) if v.size > 1 else math.nan
                 for n, v in values.items()},
        ))
    return out


def _metrics(rows: list[SummaryRow]) -> list[str]:
    names: list[str] = []
    for r in rows:
        names += [n for n in r.mean if n not in names]
    return names


def _fmt(mean: float, std: float) -> str:
    if math.isnan(mean):
        return ""
    return f"{mean:.4g}" if math.isnan(std) else f"{mean:.4g} ± {std:.2g}"


def to_markdown(title: str, rows: list[SummaryRow]) -> str:
    """A Markdown table: configuration, seeds, then ``mean ± std`` of every metric."""
    names = _metrics(rows)
    header = ["configuration", "n", "failed", *names]
    lines = [f"## Sweep {title}", "",
             "Mean ± sample standard deviation over the finished seeds; elapsed_s: the "
             "compute time of one run, s.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [r.label, str(r.n_seeds), str(r.failed),
                 *(_fmt(r.mean.get(n, math.nan), r.std.get(n, math.nan)) for n in names)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_csv(rows: list[SummaryRow]) -> str:
    """CSV: configuration, overrides (JSON), n_seeds, seeds, failed, ``<m>_mean``, ``<m>_std``."""
    names = _metrics(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["configuration", "overrides", "n_seeds", "seeds", "failed",
                *(f"{n}_{s}" for n in names for s in ("mean", "std"))])
    for r in rows:
        stats = []
        for n in names:
            stats += [repr(r.mean.get(n, math.nan)), repr(r.std.get(n, math.nan))]
        w.writerow([r.label, json.dumps(r.overrides, separators=(",", ":")), r.n_seeds,
                    " ".join("" if s is None else str(s) for s in r.seeds), r.failed, *stats])
    return buf.getvalue()


def write_sweep_summary(sweep_dir: Path) -> tuple[list[SummaryRow], list[Path]]:
    """Write ``sweep_summary.md`` and ``.csv`` into ``sweep_dir``; return the rows, paths."""
    rows = aggregate_sweep(sweep_dir)
    md = sweep_dir / f"{SUMMARY_STEM}.md"
    cs = sweep_dir / f"{SUMMARY_STEM}.csv"
    write_file(md, to_markdown(sweep_dir.name, rows))
    write_file(cs, to_csv(rows))
    return rows, [md, cs]
