"""quadswarm compare: statistics on hand-made numbers (against numpy and scipy directly),
evaluations to 1 %, the band, the baseline choice, and the command on a real small sweep."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from quadswarm_cli.errors import ConfigError
from quadswarm_cli.runners.compare import (
    RunCurve,
    band,
    compare_curves,
    evaluations_to,
    pick_baseline,
)

from .conftest import invoke

A = '{"optimizer":"pso"}'
B = '{"optimizer":"de"}'


def _curve(cfg: str, seed: int, evaluations, best) -> RunCurve:
    return RunCurve(cfg, seed, np.array(evaluations, dtype=float), np.array(best, dtype=float))


def _hand_made() -> list[RunCurve]:
    # A: four seeds, generations after 20, 30, 40 evaluations; B: three seeds, 10, 20, ..
    return [
        _curve(A, 0, [20, 30, 40], [15.0, 12.0, 10.0]),
        _curve(A, 1, [20, 30, 40], [14.0, 13.0, 12.0]),
        _curve(A, 2, [20, 30, 40], [11.0, 11.0, 11.0]),
        _curve(A, 3, [20, 30, 40], [20.0, 16.0, 13.0]),
        _curve(B, 0, [10, 20, 30, 40], [30.0, 9.0, 8.05, 8.0]),
        _curve(B, 1, [10, 20, 30, 40], [12.0, 9.5, 9.5, 9.5]),
        _curve(B, 2, [10, 20, 30, 40], [25.0, 25.0, 20.0, 20.0]),
    ]


def test_final_cost_statistics_equal_numpy_and_scipy():
    c = compare_curves(_hand_made(), baseline="pso")
    a, b = c.configurations
    assert (a.label, b.label) == ("optimizer=pso", "optimizer=de")
    fa, fb = np.array([10.0, 12.0, 11.0, 13.0]), np.array([8.0, 9.5, 20.0])
    np.testing.assert_array_equal(a.final, fa)
    # numpy's linear quartiles of [10, 11, 12, 13]: 10.75, 11.5, 12.25
    assert (a.stats.q1, a.stats.median, a.stats.q3) == (10.75, 11.5, 12.25)
    assert a.stats.iqr == 1.5 and (a.stats.minimum, a.stats.maximum) == (10.0, 13.0)
    assert (b.stats.q1, b.stats.median, b.stats.q3) == (8.75, 9.5, 14.75)
    assert a.p_value is None and c.baseline == "optimizer=pso"
    assert b.p_value == mannwhitneyu(fb, fa, alternative="two-sided").pvalue
    # by hand: U of B = #(b > a) = 4 (the 20 beats all four); of the C(7, 3) = 35 equally
    # likely rankings, 1 + 1 + 2 + 3 + 4 = 11 have U <= 4 (partitions of U into at most 3
    # parts <= 4), so the exact two-sided p = 2 * 11/35
    assert b.p_value == pytest.approx(22 / 35, rel=1e-12)


def test_evaluations_to_one_percent_of_the_best_cost_any_run_reached():
    c = compare_curves(_hand_made())
    assert c.best_cost == 8.0 and c.target == pytest.approx(8.08)
    a, b = c.configurations
    # B seed 0 reached 8.05 <= 8.08 after 30 evaluations; no other run came within 1 %
    np.testing.assert_array_equal(b.to_target, [30.0, math.inf, math.inf])
    assert b.reached == 1 and b.to_target_median == math.inf and b.to_target_min == 30
    assert a.reached == 0 and a.to_target_min == math.inf
    assert evaluations_to(np.array([10.0, 20.0, 30.0]), np.array([5.0, 1.0, 1.0]), 1.01) == 20
    assert evaluations_to(np.array([10.0]), np.array([5.0]), 1.0) == math.inf
    # a target reached at the first generation counts its evaluations
    assert evaluations_to(np.array([60.0, 90.0]), np.array([1.0, 1.0]), 1.0) == 60


def test_band_holds_each_run_between_its_generations():
    runs = [_curve(A, 0, [10, 30], [4.0, 2.0]), _curve(A, 1, [20, 30], [6.0, 1.0])]
    grid, q = band(runs)
    np.testing.assert_array_equal(grid, [10, 20, 30])
    # at 10 only run 0 exists (4), at 20 run 0 still 4 and run 1 is 6, at 30: 2 and 1
    np.testing.assert_allclose(q[1], [4.0, 5.0, 1.5])
    np.testing.assert_allclose(q[0], [4.0, 4.5, 1.25])
    np.testing.assert_allclose(q[2], [4.0, 5.5, 1.75])


def test_baseline_by_label_or_value_and_a_bad_one_is_a_clear_error():
    labels = ["optimizer=pso", "optimizer=de"]
    overrides = [{"optimizer": "pso"}, {"optimizer": "de"}]
    assert pick_baseline(labels, overrides, None) == 0
    assert pick_baseline(labels, overrides, "optimizer=de") == 1
    assert pick_baseline(labels, overrides, "de") == 1
    with pytest.raises(ConfigError, match="optimizer=pso, optimizer=de"):
        pick_baseline(labels, overrides, "cma")


SWEEP = """\
name: tiny
base:
  kind: tune
  pso: {particles: 4, steps: 3}
  simulation: {t_f: 0.2, dt: 0.002}
grid:
  optimizer: [random, de]
seeds: 3
"""


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    from quadswarm_cli.runners.sweep import run_sweep
    from quadswarm_cli.sweep.spec import load_sweep

    root = tmp_path_factory.mktemp("cmp")
    (root / "tiny.yaml").write_text(SWEEP)
    out = root / "sweep"
    outcome = run_sweep(load_sweep(root / "tiny.yaml"), out, engine="local-sync")
    assert outcome.ok
    return out


def test_compare_command_writes_numeric_csv_markdown_and_figures(runner, tiny_sweep, tmp_path):
    from quadswarm_cli import results

    r = invoke(runner, "compare", tiny_sweep, "--baseline", "random", "--out-dir", tmp_path,
               "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["kind"] == "compare" and doc["baseline"] == "optimizer=random"
    by = {c["configuration"]: c for c in doc["configurations"]}
    assert set(by) == {"optimizer=random", "optimizer=de"}
    # the final costs are the files' best costs (read_summary), seed by seed
    with open(tiny_sweep / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for cfg in by.values():
        want = sorted(results.read_summary(tiny_sweep / f"{row['hash']}.h5")["best_cost"]
                      for row in rows if json.loads(row["overrides"]) == cfg["overrides"])
        assert sorted(cfg["final"]) == want
        assert cfg["final_median"] == float(np.median(want))
    de, rnd = by["optimizer=de"], by["optimizer=random"]
    assert rnd["p_value"] is None
    assert de["p_value"] == mannwhitneyu(de["final"], rnd["final"],
                                         alternative="two-sided").pvalue
    with open(tmp_path / "compare.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    for row in table:
        for col in ("final_median", "final_q1", "final_q3", "final_iqr", "final_min",
                    "final_max"):
            float(row[col])
        assert row["evals_to_1pct_median"] == "" or float(row["evals_to_1pct_median"]) > 0
    md = (tmp_path / "compare.md").read_text()
    assert "| optimizer=de |" in md and "Mann-Whitney" in md
    for png in ("convergence.png", "final_costs.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_figures_show_the_medians_and_the_band(tiny_sweep):
    from quadswarm_cli.report.compare import figures
    from quadswarm_cli.runners.compare import compare

    c = compare(tiny_sweep)
    fig = figures(c)["convergence"]
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    for s, line in zip(c.configurations, ax.lines, strict=False):
        np.testing.assert_array_equal(line.get_ydata(), s.curve[1])
        np.testing.assert_array_equal(line.get_xdata(), s.grid)
    assert len(ax.collections) == len(c.configurations)  # one IQR band each


def test_compare_refuses_a_bad_baseline_and_a_directory_without_runs(runner, tiny_sweep,
                                                                     tmp_path):
    r = invoke(runner, "compare", tiny_sweep, "--baseline", "cma", "--out-dir", tmp_path)
    assert r.exit_code == 2 and "--baseline" in r.stderr and "optimizer=de" in r.stderr
    assert not (tmp_path / "compare.csv").exists()
    r = invoke(runner, "compare", tmp_path)
    assert r.exit_code == 2 and "runs.csv" in r.stderr
