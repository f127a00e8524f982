"""Reliability: hostile inputs, resource bounds, outputs that cannot lose work.

Each case asserts the promise of README *What quadswarm promises*: exit code 2
(or a clean, resumable stop), one message naming the key or the file, no
``Traceback``, and nothing half-written left behind. Cases that need a
subprocess (resource limits, concurrent writers, real memory) are marked
``slow`` and still run in CI.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from quadswarm_cli.config import loader
from quadswarm_cli.errors import QUOTE_CHARS, ConfigError
from tests.conftest import invoke

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def _refused(result, *needles: str) -> str:
    """Exit code 2, no traceback, every needle in the message; returns the output."""
    text = result.output  # stdout and stderr as the user sees them
    assert result.exit_code == 2, text
    assert "Traceback" not in text
    for n in needles:
        assert n in text, (n, text)
    return text


def _write(tmp_path: Path, text: str, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# --- YAML bombs ------------------------------------------------------------------------------

#: the "billion laughs": 9 levels of 9 aliases = 9**9 (387 million) leaves in ~500 bytes
BILLION_LAUGHS = "kind: tune\n" + "a0: &a0 [lol]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))


def test_alias_bomb_is_refused_before_expansion(tmp_path, runner):
    path = _write(tmp_path, BILLION_LAUGHS)
    assert path.stat().st_size < 600
    t = time.perf_counter()
    text = _refused(invoke(runner, "validate", path), "aliases expand beyond", str(path))
    assert time.perf_counter() - t < 5.0  # refused, not expanded (took 160 s and 11 GB)
    assert len(text) < 1000


def test_few_aliases_are_fine(tmp_path):
    path = _write(tmp_path, "kind: simulate\ngains: &g {k_z: 139.8, k_phi: 16.09, "
                  "k_theta: 18.91, k_psi: 15.15, c_z: 2.84, c_phi: 2.35, c_theta: 2.42, "
                  "c_psi: 2.2}\nbounds: {upper: {<<: *g, k_z: 200}}\n")
    data = loader.read_yaml(path)
    assert data["bounds"]["upper"]["k_phi"] == 16.09 and data["bounds"]["upper"]["k_z"] == 200


def test_recursive_alias_is_refused(tmp_path, runner):
    path = _write(tmp_path, "kind: tune\nx: &x [1, *x]\n")
    _refused(invoke(runner, "validate", path), "refers to itself")


def test_deep_nesting_is_refused(tmp_path, runner):
    depth = 100_000
    path = _write(tmp_path, "kind: tune\nx: " + "[" * depth + "]" * depth + "\n")
    _refused(invoke(runner, "validate", path), "nested deeper than", "line 2")


def test_deep_alias_chain_is_refused(tmp_path):
    # each line is shallow; the aliases make it 60 levels deep once expanded
    text = "kind: tune\nb0: &b0 [1]\n" + "".join(
        f"b{i}: &b{i} [*b{i - 1}]\n" for i in range(1, 60))
    with pytest.raises(ConfigError, match="aliases expand beyond"):
        loader.read_yaml(_write(tmp_path, text))


def test_huge_file_is_refused_unread(tmp_path, runner):
    path = tmp_path / "big.yaml"
    with path.open("wb") as fh:
        fh.write(b"kind: tune\nx: '")
        fh.seek(loader.MAX_FILE_BYTES + 10)
        fh.write(b"'\n")
    _refused(invoke(runner, "validate", path), "larger than 16 MiB")


def test_huge_value_is_quoted_short(tmp_path, runner):
    big = "A" * 5_000_000
    path = _write(tmp_path, f"kind: tune\nunknown_key: '{big}'\npso: {{particles: '{big}'}}\n")
    text = _refused(invoke(runner, "validate", path), "unknown_key", "pso.particles",
                    "5,000,002 characters")
    assert len(text) < 4 * QUOTE_CHARS + 1000


def test_alias_bomb_in_a_set_value_is_refused(runner):
    value = "[&a [1,1,1,1,1,1,1,1,1,1], " + ", ".join(
        f"&a{i} [{', '.join(['*a' if i == 0 else f'*a{i - 1}'] * 10)}]" for i in range(6)) + "]"
    _refused(invoke(runner, "validate", CONFIGS / "pso_quick.yaml", "--set", f"pso.x={value}"),
             "aliases expand beyond")


def test_many_problems_are_counted_not_listed(tmp_path, runner):
    rows = ", ".join("[.nan, 0, 0]" for _ in range(500))
    path = _write(tmp_path, "kind: swarm\nagents: {positions: [[0, 0, 0], [1, 1, 1]]}\n"
                  f"nodes: {{fixed: [{rows}]}}\n")
    text = _refused(invoke(runner, "validate", path), "nodes.fixed.0.0", "finite",
                    f"and {500 - loader.MAX_PROBLEMS} more")
    assert text.count("\n") < loader.MAX_PROBLEMS + 10


# --- numbers at the edges --------------------------------------------------------------------

EDGE_VALUES = [
    # (config, --set, key path in the message, words of the message)
    ("formation.yaml", "nodes.fixed=[[.nan, 0, 5], [3, 0, 5]]", "nodes.fixed.0.0", "finite"),
    ("formation.yaml", "nodes.fixed=[[1e300, 0, 5], [3, 0, 5]]", "nodes.fixed.0.0", "less than"),
    ("formation.yaml", "agents.positions=[[.inf, 0, 0], [1, 0, 0]]", "agents.positions.0.0",
     "finite"),
    ("formation.yaml", "apf.de=1.0e300", "apf.de", "less than"),
    ("formation.yaml", "apf.de=.nan", "apf.de", "finite"),
    ("formation.yaml", "apf.cm=1.0e-300", "apf.cm", "greater than"),
    ("formation.yaml", "apf.cm=1.0e300", "apf.cm", "less than"),
    ("formation.yaml", "apf.kr=.inf", "apf.kr", "finite"),
    ("formation.yaml", "apf.cs=1.0e6", "apf.cs", "less than"),
    ("formation.yaml", "control.K=[.inf, 2, 2]", "control.K.0", "finite"),
    ("formation.yaml", "events.failures=[{agent: 0, time: .nan}]", "events.failures.0.time",
     "finite"),
    ("formation.yaml", "output.every=100000000000000000000", "output.every", "less than"),
    ("large_swarm.yaml", "agents.random.seed=9223372036854775808", "agents.random.seed",
     "less than or equal to 9223372036854775807"),
    ("large_swarm.yaml", "agents.random.seed=-1", "agents.random.seed", "greater than"),
    ("pso_quick.yaml", "seed=9223372036854775808", "seed", "9223372036854775807"),
    ("pso_quick.yaml", "seed=100000000000000000000000000000", "seed", "less than"),
    ("pso_quick.yaml", "vehicle.m=.inf", "vehicle.m", "finite"),
    ("pso_quick.yaml", "vehicle.m=-.inf", "vehicle.m", "finite"),
    ("pso_quick.yaml", "vehicle.Ixx=.nan", "vehicle.Ixx", "finite"),
    ("pso_quick.yaml", "cost.alpha.E.z=.inf", "cost.alpha.E.z", "finite"),
    ("pso_quick.yaml", "cost.divergence_penalty=.inf", "cost.divergence_penalty", "finite"),
    ("pso_quick.yaml", "cost.tau_penalty=.nan", "cost.tau_penalty", "finite"),
    ("pso_quick.yaml", "bounds.upper.k_z=.inf", "bounds.upper.k_z", "finite"),
    ("pso_quick.yaml", "simulation.dt=.nan", "simulation.dt", "finite"),
    ("pso_quick.yaml", "simulation.t_f=.inf", "simulation.t_f", "finite"),
    ("pso_quick.yaml", "signals.sine_omega=.inf", "signals.sine_omega", "finite"),
    ("thesis_gains.yaml", "gains.k_z=.nan", "gains.k_z", "finite"),
    ("thesis_gains.yaml", "vehicle.omega_max=.inf", "vehicle.omega_max", "finite"),
]


@pytest.mark.parametrize(("config", "setting", "key", "words"), EDGE_VALUES,
                         ids=[f"{c}:{s[:40]}" for c, s, _, _ in EDGE_VALUES])
def test_edge_numbers_are_refused_with_the_key(runner, config, setting, key, words):
    _refused(invoke(runner, "validate", CONFIGS / config, "--set", setting), key, words)


def test_largest_seed_is_accepted_and_stored(tmp_path, runner):
    import h5py

    out = tmp_path / "s.h5"
    r = invoke(runner, "tune", CONFIGS / "pso_quick.yaml", "--set", f"seed={2**63 - 1}",
               "--set", "pso.particles=2", "--set", "pso.steps=1", "--set",
               "simulation.t_f=0.05", "--out", out, "-q")
    assert r.exit_code == 0, r.output
    with h5py.File(out) as f:
        assert int(f.attrs["seed"]) == 2**63 - 1

