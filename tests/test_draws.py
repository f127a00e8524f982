"""Monte-Carlo sweeps: values drawn per seed, and the swarm summaries over seeds."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

import quadswarm_cli as qs
from quadswarm_cli.errors import ConfigError
from quadswarm_cli.sweep.aggregate import aggregate_sweep
from quadswarm_cli.sweep.spec import draw_values, plan_sweep

from .conftest import invoke

TEMPLATE = {"events.failures": [{"agent": {"integers": [0, 4]},
                                 "time": {"uniform": [10.0, 50.0]}}],
            "apf.de": {"choice": [2.0, 3.0]}, "apf.cs": {"normal": [3.0, 0.1]}}


def test_draws_depend_on_the_seed_alone_and_stay_in_their_ranges():
    a = [draw_values(TEMPLATE, s) for s in range(200)]
    assert a == [draw_values(TEMPLATE, s) for s in range(200)]  # reproducible
    agents = np.array([d["events.failures"][0]["agent"] for d in a])
    times = np.array([d["events.failures"][0]["time"] for d in a])
    assert set(agents) == {0, 1, 2, 3}  # hi is exclusive
    assert times.min() >= 10.0 and times.max() < 50.0 and np.ptp(times) > 30
    assert {d["apf.de"] for d in a} == {2.0, 3.0}
    cs = np.array([d["apf.cs"] for d in a])
    assert abs(cs.mean() - 3.0) < 0.03 and abs(cs.std() - 0.1) < 0.03
    assert len({d["events.failures"][0]["time"] for d in a}) == 200


@pytest.mark.parametrize(("draw", "words"), [
    ({"apf.de": {"uniform": [3.0, 2.0]}}, "lo < hi"),
    ({"apf.de": {"integers": [0.5, 3]}}, "integers"),
    ({"apf.de": {"normal": [1.0, -1.0]}}, "std > 0"),
    ({"apf.de": {"choice": []}}, "non-empty"),
    ({"apf.de": {"uniform": "wide"}}, "two numbers"),
])
def test_bad_draws_name_the_key(draw, words):
    data = {"base": {"kind": "swarm", "agents": {"positions": [[0, 0, 0], [3, 0, 0]]},
                     "nodes": {"fixed": [[0, 0, 0]]}}, "draw": draw, "seeds": 2}
    with pytest.raises(ConfigError, match=words) as info:
        plan_sweep(data, name="bad")
    assert "draw.apf.de" in str(info.value)


def test_draws_need_seeds_and_a_kind_without_a_seed_needs_draws_for_seeds():
    base = {"kind": "swarm", "agents": {"positions": [[0, 0, 0], [3, 0, 0]]}}
    with pytest.raises(ConfigError, match="needs seeds"):
        plan_sweep({"base": base, "draw": {"apf.de": {"uniform": [2, 3]}}}, name="x")
    with pytest.raises(ConfigError, match="has no seed"):
        plan_sweep({"base": str(Path(__file__).resolve().parents[1] / "configs"
                                / "thesis_gains.yaml"), "seeds": 3}, name="x")
    # a swarm has a seed (its communication model's): seeds alone set it
    plan = plan_sweep({"base": base, "seeds": 3}, name="x")
    assert [r.config.seed for r in plan.runs] == [0, 1, 2]
    with pytest.raises(ConfigError, match="one place only"):
        plan_sweep({"base": base, "seeds": 2, "grid": {"apf.de": [2.0, 3.0]},
                    "draw": {"apf.de": {"uniform": [2, 3]}}}, name="x")


SWEEP = """
name: mc
base: {path}
set: {{simulation.t_f: 6.0, simulation.dt: 0.02, output.every: 5,
       expect: {{collisions_max: 0, nodes_occupied: 5}}}}
draw:
  apf.de: {{uniform: [1.5, 3.0]}}
seeds: 5
"""


def test_a_swarm_monte_carlo_sweep_summarises_quantiles_and_expectations(runner, tmp_path):
    from quadswarm_cli.config.shipped import shipped

    spec = tmp_path / "mc.yaml"
    spec.write_text(SWEEP.format(path=shipped("inline")))
    out = tmp_path / "mc"
    r = invoke(runner, "sweep", spec, "--sync", "--out-dir", out, "-q")
    assert r.exit_code in (0, 1), r.output  # exit 1 would only mean a run failed
    index = list(csv.DictReader(io.StringIO((out / "runs.csv").read_text())))
    assert len(index) == 5 and all(row["drawn"].startswith('{"apf.de"') for row in index)
    runs = [qs.open_result(out / f"{row['hash']}.h5") for row in index]
    des = [yaml_de(run) for run in runs]
    assert len(set(des)) == 5 and all(1.5 <= d < 3.0 for d in des)
    (row,) = aggregate_sweep(out)  # one configuration: the drawn values are not part of it
    sep = np.array([run.metrics["min_separation"] for run in runs])
    np.testing.assert_allclose(row.quantiles["min_separation"],
                               np.quantile(sep, [0, 0.25, 0.5, 0.75, 1]))
    for name in ("collisions", "nodes_occupied"):
        met = np.mean([next(c.ok for c in run.checks if c.name == name) for run in runs])
        assert row.met[name] == pytest.approx(met)
    md = (out / "sweep_summary.md").read_text()
    assert "| min_separation |" in md and "| nodes_occupied |" in md


def yaml_de(result) -> float:
    return float(result.config["apf"]["de"])
