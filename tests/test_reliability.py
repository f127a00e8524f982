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


@pytest.mark.parametrize("depth", [loader.MAX_DEPTH + 1, 100_000])
def test_deep_nesting_is_refused(tmp_path, runner, depth):
    path = _write(tmp_path, "kind: tune\nx: " + "[" * depth + "]" * depth + "\n")
    text = _refused(invoke(runner, "validate", path), "line 2")
    # ours, or libyaml's own bound (1000 levels) where PyYAML uses it
    assert "nested deeper than 32 levels" in text or "maximum nesting depth" in text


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


# --- the memory budget -----------------------------------------------------------------------

BUDGET_CASES = [
    # (command, config, --set, the key the message must blame)
    ("tune", "pso_30x100.yaml", ["pso.particles=100000", "pso.steps=100000",
                                 "simulation.t_f=0.01"], "pso.particles = 100000"),
    ("tune", "pso_30x100.yaml", ["simulation.t_f=3600", "simulation.dt=1e-5"],
     "simulation.dt = 1e-05"),
    ("simulate", "thesis_gains.yaml", ["simulation.dt=1e-9"], "simulation.dt = 1e-09"),
    ("swarm", "failure.yaml", ["simulation.dt=1e-9"], "simulation.dt = 1e-09"),
    ("swarm", "large_swarm.yaml", ["agents.count=1000000", "output.every=1"],
     "output.every = 1"),
    ("simulate", "thesis_gains.yaml", ["simulation.dt=5e-324"], "simulation.dt"),
]


@pytest.mark.parametrize(("command", "config", "sets", "key"), BUDGET_CASES,
                         ids=[f"{c}:{' '.join(s)}" for c, _, s, _ in BUDGET_CASES])
def test_budget_refuses_before_running(tmp_path, runner, monkeypatch, command, config, sets,
                                       key):
    monkeypatch.setenv("QUADSWARM_MAX_MEMORY", "16G")
    monkeypatch.setenv("QUADSWARM_MAX_TIME", "none")  # the memory limit alone
    out = tmp_path / "sub" / "out.h5"
    args = [command, CONFIGS / config, "--out", out, "-q"]
    for s in sets:
        args += ["--set", s]
    t = time.perf_counter()
    _refused(invoke(runner, *args), "needs an estimated", "more than the limit of 14.9 GiB",
             key, "QUADSWARM_MAX_MEMORY")
    assert time.perf_counter() - t < 10.0
    assert not (tmp_path / "sub").exists()  # nothing computed, nothing written


TIME_CASES = [
    ("tune", "pso_30x100.yaml", ["pso.particles=20000"], "pso.particles = 20000"),
    ("tune", "pso_30x100.yaml", ["simulation.t_f=3600", "pso.particles=100"],
     "simulation.t_f = 3600"),
    ("swarm", "large_swarm.yaml", ["agents.count=20000", "simulation.t_f=3600"],
     "simulation.t_f = 3600"),
]


@pytest.mark.parametrize(("command", "config", "sets", "key"), TIME_CASES,
                         ids=[f"{c}:{' '.join(s)}" for c, _, s, _ in TIME_CASES])
def test_time_budget_refuses_long_runs_before_running(tmp_path, runner, monkeypatch, command,
                                                      config, sets, key):
    """Runs that fit in memory (the fused kernel keeps little) but would run for hours."""
    monkeypatch.setenv("QUADSWARM_MAX_TIME", "1h")
    out = tmp_path / "sub" / "out.h5"
    args = [command, CONFIGS / config, "--out", out, "-q"]
    for s in sets:
        args += ["--set", s]
    t = time.perf_counter()
    _refused(invoke(runner, *args), "would take an estimated", "more than the limit of 1 h",
             key, "QUADSWARM_MAX_TIME")
    assert time.perf_counter() - t < 10.0
    assert not (tmp_path / "sub").exists()
    monkeypatch.setenv("QUADSWARM_MAX_TIME", "soon")
    _refused(invoke(runner, *args), "QUADSWARM_MAX_TIME", "'soon'")


def test_budget_limit_from_the_environment(runner, monkeypatch, tmp_path):
    from quadswarm_cli.config import budget

    cfg = loader.load(CONFIGS / "pso_quick.yaml")
    est = budget.estimate(cfg)
    assert budget.BASELINE_BYTES < est.memory < budget.BASELINE_BYTES + 2**30
    monkeypatch.setenv("QUADSWARM_MAX_MEMORY", str(int(est.memory) - 1))
    _refused(invoke(runner, "tune", CONFIGS / "pso_quick.yaml", "--out", tmp_path / "q.h5"),
             "$QUADSWARM_MAX_MEMORY")
    monkeypatch.setenv("QUADSWARM_MAX_MEMORY", "banana")
    _refused(invoke(runner, "tune", CONFIGS / "pso_quick.yaml", "--out", tmp_path / "q.h5"),
             "'banana'", "8G")
    assert budget.check(cfg, limit="none") == est
    assert budget.parse_size("2GiB") == 2 * 2**30 and budget.parse_size("1.5e9") == 1.5e9
    assert not (tmp_path / "q.h5").exists()


def test_budget_grows_with_what_drives_it():
    """The estimate is linear in the batch and in the samples (a property a wrong
    formula, e.g. one ignoring dt, would break)."""
    from quadswarm_cli.config import budget

    def arrays(path, *sets):
        return budget.estimate(loader.load(CONFIGS / path, list(sets))).memory \
            - budget.BASELINE_BYTES

    def part(path, name, *sets):
        return budget.estimate(loader.load(CONFIGS / path, list(sets))).parts[name]

    one = arrays("pso_30x100.yaml")
    history = "history (K, N, 8) and its copy"
    assert part("pso_30x100.yaml", history, "pso.particles=60") == pytest.approx(
        2 * part("pso_30x100.yaml", history), rel=0.03)  # + a fixed 12 per row
    responses = "winner: flight responses y, u (B, T, 4)"
    assert part("pso_30x100.yaml", responses, "simulation.dt=0.0005") == pytest.approx(
        2 * part("pso_30x100.yaml", responses), rel=1e-3)
    assert arrays("pso_30x100.yaml", "simulation.dt=0.0005") > 1.9 * one
    sw = [arrays("failure.yaml", f"simulation.t_f={t}") for t in (60, 120, 180)]
    assert sw[2] - sw[1] == pytest.approx(sw[1] - sw[0], rel=0.02) and sw[1] > sw[0]


def test_budget_counts_every_ensemble_member():
    """A robust tune flies each gain set on all M members: its work is M times the
    nominal run's and its per-flight memory grows with M (a formula that forgot the
    ensemble, as the first one did, estimates the robust run as a nominal one)."""
    from quadswarm_cli.config import budget

    robust = loader.load(CONFIGS / "robust_30x100.yaml", [])
    members = robust.ensemble.members
    nominal = robust.model_copy(update={"ensemble": None})
    er, en = budget.estimate(robust), budget.estimate(nominal)
    assert members > 1
    assert er.work["flight_steps"] == members * en.work["flight_steps"]
    stats = "per-flight statistics"
    assert er.parts[stats] == pytest.approx(members * en.parts[stats])
    assert ("ensemble.members", members) in er.drivers
    assert er.memory > en.memory


def test_sweep_refuses_an_oversized_run_before_any_runs(tmp_path, runner, monkeypatch):
    monkeypatch.setenv("QUADSWARM_MAX_MEMORY", "16G")
    monkeypatch.setenv("QUADSWARM_MAX_TIME", "none")  # the memory limit alone
    sweep = _write(tmp_path, f"base: {CONFIGS / 'pso_quick.yaml'}\n"
                   "set: {pso.steps: 100000, simulation.t_f: 0.01}\n"
                   "grid:\n  pso.particles: [2, 100000]\n", name="sw.yaml")
    _refused(invoke(runner, "sweep", sweep, "--sync", "--out-dir", tmp_path / "runs", "-q"),
             "run pso.particles=100000", "pso.particles = 100000")
    assert not (tmp_path / "runs").exists()


#: runs the command from a small process: a child forked from this (large) test process
#: would start with its peak RSS already at pytest's (ru_maxrss counts the time before exec)
_LAUNCHER = ("import os, subprocess, sys\n"
             "p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, "
             "stderr=subprocess.DEVNULL)\n"
             "_, status, usage = os.wait4(p.pid, 0)\n"
             "print(status, usage.ru_maxrss * 1024)\n")


def _peak_rss(args: list[str], cwd: Path) -> tuple[int, int]:
    """``(exit status, peak RSS in bytes)`` of a command, run by a small launcher."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _LAUNCHER, *args], cwd=cwd,
                         capture_output=True, text=True, check=True)
    status, rss = out.stdout.split()
    return int(status), int(rss)


RSS_CASES = [
    ("simulate", "thesis_gains.yaml", ["simulation.t_f=150", "simulation.dt=0.0001"]),
    # the fused kernel keeps no population responses: the winner's recorded flights and
    # the thesis gain sets are what grows, so long flights make the case
    ("tune", "pso_quick.yaml", ["simulation.t_f=150", "simulation.dt=0.0001",
                                "pso.particles=2", "pso.steps=1"]),
    ("tune", "pso_quick.yaml", ["simulation.t_f=40", "simulation.dt=0.0001",
                                "pso.particles=2", "pso.steps=1", "signals.mode=decoupled",
                                "cost.kind=mse"]),
    ("swarm", "formation.yaml", ["simulation.t_f=260", "simulation.dt=0.001",
                                 "output.every=1"]),
]


@pytest.mark.slow
@pytest.mark.parametrize(("command", "config", "sets"), RSS_CASES,
                         ids=[f"{c}:{' '.join(s)}" for c, _, s in RSS_CASES])
def test_budget_bounds_the_measured_peak(tmp_path, command, config, sets):
    """Estimate >= measured peak RSS of the real run, and within a factor 2.5 of it."""
    import sys

    from quadswarm_cli.config import budget

    exe = Path(sys.executable).with_name("quadswarm")
    args = [str(exe), command, str(CONFIGS / config), "--out", str(tmp_path / "o.h5"), "-q"]
    for s in sets:
        args += ["--set", s]
    # a first run of a fresh install compiles the kernels (LLVM peaks near 2.2 GiB here,
    # once); warm the on-disk cache with a short run so that the run measured is the
    # steady state the budget estimates
    short = [a if not a.startswith("simulation.t_f=") else "simulation.t_f=0.05" for a in args]
    _peak_rss([*short[:4], str(tmp_path / "warm.h5"), *short[5:]], tmp_path)
    status, rss = _peak_rss(args, tmp_path)
    assert status in (0, 256), status  # swarm: exit 1 when its expectations are unmet
    est = budget.estimate(loader.load(CONFIGS / config, sets)).memory
    assert rss > 400 * 2**20  # well above the ~240 MiB baseline: a real test of the model
    assert rss <= est <= 2.5 * rss, (rss / 2**20, est / 2**20)


# --- outputs: checked before computing -------------------------------------------------------

SIM = CONFIGS / "thesis_gains.yaml"
SHORT = ["--set", "simulation.t_f=0.2"]
OUTPUT_CASES = [
    # (--out relative to tmp_path or absolute, words of the message)
    ("a_directory", "is a directory"),
    ("/dev/null", "is a device"),
    ("/sys/quadswarm-test.h5", "cannot write in /sys"),
    ("/sys/no/such/dir/x.h5", "cannot write in /sys"),
    ("a_file/x.h5", "exists and is not a directory"),
]


@pytest.mark.parametrize(("out", "words"), OUTPUT_CASES, ids=[o for o, _ in OUTPUT_CASES])
@pytest.mark.parametrize("command", ["simulate", "tune", "swarm"])
def test_unwritable_outputs_are_refused_before_computing(tmp_path, runner, monkeypatch, out,
                                                         words, command):
    import stat

    (tmp_path / "a_directory").mkdir()
    (tmp_path / "a_file").write_text("x")
    config = {"simulate": SIM, "tune": CONFIGS / "pso_quick.yaml",
              "swarm": CONFIGS / "formation.yaml"}[command]
    called = []
    monkeypatch.setattr("quadswarm_cli.config.budget.estimate",
                        lambda cfg: called.append(cfg))  # would fail if it ran
    target = out if out.startswith("/") else str(tmp_path / out)
    _refused(invoke(runner, command, config, *SHORT, "--out", target, "-q"), words)
    assert not called  # refused before the budget, before any flight
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_directory", "a_file"]
    assert not any((tmp_path / "a_directory").iterdir())
    assert stat.S_ISCHR(Path("/dev/null").stat().st_mode)


def test_missing_directories_are_made_and_removed_on_refusal(tmp_path, runner, monkeypatch):
    out = tmp_path / "a" / "b" / "s.h5"
    monkeypatch.setenv("QUADSWARM_MAX_MEMORY", "1M")
    _refused(invoke(runner, "simulate", SIM, *SHORT, "--out", out, "-q"), "needs an estimated")
    assert not (tmp_path / "a").exists()
    monkeypatch.delenv("QUADSWARM_MAX_MEMORY")
    assert invoke(runner, "simulate", SIM, *SHORT, "--out", out, "-q").exit_code == 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["s.h5"]  # no lock, no temp


def test_read_only_directory_is_refused(tmp_path, runner):
    """A read-only tmpfs where this process may mount one (root), else a mode-0555
    directory (which binds an unprivileged user)."""
    import os
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)],
        capture_output=True).returncode == 0
    if not mounted:
        ro.chmod(0o555)
    try:
        if not mounted and os.access(ro, os.W_OK):
            pytest.skip("running as root without mount: neither read-only variant binds")
        for command, config in (("simulate", SIM), ("tune", CONFIGS / "pso_quick.yaml")):
            _refused(invoke(runner, command, config, *SHORT, "--out", ro / "x.h5", "-q"),
                     f"cannot write in {ro}")
        assert not any(ro.iterdir())
    finally:
        if mounted:
            subprocess.run(["umount", str(ro)], check=True)
        else:
            ro.chmod(0o755)


# --- outputs: one writer at a time -----------------------------------------------------------

def _dead_pid() -> int:
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_lock_and_dead_writers_temps_are_taken_over(tmp_path, runner):
    import json
    import socket

    out = tmp_path / "s.h5"
    pid = _dead_pid()
    lock = tmp_path / "s.h5.lock"
    lock.write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "token": "x"}))
    garbage = tmp_path / f".s.h5.{pid}.deadbeef.tmp"
    garbage.write_bytes(b"half a file")
    assert invoke(runner, "simulate", SIM, *SHORT, "--out", out, "-q").exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]


def test_a_live_or_foreign_lock_refuses_a_second_writer(tmp_path, runner):
    import json
    import os
    import socket

    out = tmp_path / "s.h5"
    lock = tmp_path / "s.h5.lock"
    for info in ({"pid": os.getppid(), "host": socket.gethostname(), "token": "x"},
                 {"pid": 1, "host": "another-machine", "token": "y"}):
        lock.write_text(json.dumps(info))
        text = _refused(invoke(runner, "simulate", SIM, *SHORT, "--out", out, "-q"),
                        "another quadswarm run is writing this output",
                        f"process {info['pid']} on {info['host']}", f"delete {lock}")
        assert lock.read_text() == json.dumps(info)  # not ours: untouched
        assert not out.exists(), text
    # another host's lock that its holder stopped refreshing is stale
    from quadswarm_cli.results import outputs

    old = time.time() - outputs.FOREIGN_STALE_S - 1
    os.utime(lock, (old, old))
    assert invoke(runner, "simulate", SIM, *SHORT, "--out", out, "-q").exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]


def test_a_held_lock_is_refreshed(tmp_path, monkeypatch):
    import os

    from quadswarm_cli.results import outputs

    monkeypatch.setattr(outputs, "HEARTBEAT_S", 0.01)
    out = tmp_path / "s.h5"
    with outputs.output_lock(out) as lock:
        os.utime(lock, (1.0, 1.0))
        deadline = time.monotonic() + 10
        while lock.stat().st_mtime < 2.0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert lock.stat().st_mtime > time.time() - 60
    assert not lock.exists()


def test_locks_are_released_when_a_run_fails(tmp_path):
    from quadswarm_cli.results import outputs

    out = tmp_path / "s.h5"

    @outputs.writes_output("out")
    def failing(out: Path) -> None:
        assert outputs.lock_path(out).exists()
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        failing(out)
    assert not any(tmp_path.iterdir())
    # our own lock is not taken over by a nested writer of the same output
    with outputs.output_lock(out), pytest.raises(Exception, match="another quadswarm run"):
        with outputs.output_lock(out):
            pass
    assert not any(tmp_path.iterdir())


def test_temp_names_are_unique_per_process_and_call():
    import os

    from quadswarm_cli.results import outputs

    names = {outputs.temp_name("x.h5") for _ in range(1000)}
    assert len(names) == 1000 and all(f".x.h5.{os.getpid()}." in n for n in names)


def _quadswarm() -> str:
    import sys

    return str(Path(sys.executable).with_name("quadswarm"))


@pytest.mark.slow
def test_two_concurrent_writers_of_one_output(tmp_path):
    """The second tune of one --out is refused while the first runs; after the first is
    killed (-9), its stale lock is taken over by --resume, which ends as an uninterrupted
    run does."""
    import os
    import signal
    import subprocess

    from tests.h5compare import assert_same, contents

    sets = ["--set", "pso.particles=30", "--set", "pso.steps=100", "--set", "simulation.t_f=6"]
    args = [_quadswarm(), "tune", str(CONFIGS / "pso_quick.yaml"), *sets, "-q"]
    out = tmp_path / "c.h5"
    first = subprocess.Popen([*args, "--out", str(out)], stderr=subprocess.PIPE)
    partial = tmp_path / "c.h5.partial"
    deadline = time.monotonic() + 120
    while not partial.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run([*args, "--out", str(out), "--fresh"], capture_output=True,
                            text=True)
    assert second.returncode == 2, second.stderr
    assert "another quadswarm run is writing this output" in second.stderr
    assert f"process {first.pid}" in second.stderr and "Traceback" not in second.stderr
    os.kill(first.pid, signal.SIGKILL)
    first.wait()
    first.stderr.close()
    assert not out.exists(), "the first run finished before the second started"
    assert (tmp_path / "c.h5.lock").exists()  # left by the killed writer
    resumed = subprocess.run([*args, "--out", str(out), "--resume"], capture_output=True,
                             text=True)
    assert resumed.returncode == 0, resumed.stderr
    full = tmp_path / "full.h5"
    subprocess.run([*args, "--out", str(full)], check=True)
    assert_same(contents(full), contents(out))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.h5", "full.h5"]


# --- outputs: write failures (a full disk) ---------------------------------------------------

def _limited(limit: int, args: list[str], cwd: Path):
    """Run with the file-size limit ``limit`` bytes: writes beyond it fail with EFBIG,
    as on a full disk (SIGXFSZ ignored, as a shell with ``ulimit -f`` leaves it)."""
    import resource
    import signal
    import subprocess

    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(args, cwd=cwd, capture_output=True, text=True,
                          preexec_fn=limit_files)


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir()
                  if p.name.endswith((".tmp", ".lock")))


@pytest.mark.slow
@pytest.mark.parametrize("limit", [35_000, 300_000], ids=["in-a-checkpoint", "final-file"])
def test_full_disk_during_tune_stops_cleanly_and_resumes(tmp_path, limit):
    from quadswarm_cli.results import open_result, partial_path
    from tests.h5compare import assert_same, contents

    args = [_quadswarm(), "tune", str(CONFIGS / "pso_quick.yaml"), "-q"]
    out = tmp_path / "t.h5"
    r = _limited(limit, [*args, "--out", str(out)], tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])  # not 139 (segfault)
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr
    assert "writing failed" in r.stderr and "EFBIG" in r.stderr and "--resume" in r.stderr
    assert not out.exists() and _leftovers(tmp_path) == []
    rec = open_result(partial_path(out), partial_ok=True)  # intact, consistent
    assert rec.history.positions.shape[0] >= 1
    resumed = _limited(2**30, [*args, "--out", str(out), "--resume"], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    full = tmp_path / "full.h5"
    assert _limited(2**30, [*args, "--out", str(full)], tmp_path).returncode == 0
    assert_same(contents(full), contents(out))
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
@pytest.mark.parametrize("command", ["simulate", "swarm"])
def test_full_disk_during_simulate_or_swarm_leaves_nothing(tmp_path, command):
    config = SIM if command == "simulate" else CONFIGS / "formation.yaml"
    out = tmp_path / "o.h5"
    out.write_bytes(b"the previous result")
    r = _limited(20_000, [_quadswarm(), command, str(config), "--set", "simulation.t_f=2",
                          "--out", str(out), "-q"], tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "EFBIG" in r.stderr
    assert "its previous version is intact" in r.stderr
    assert out.read_bytes() == b"the previous result" and _leftovers(tmp_path) == []


@pytest.mark.slow
def test_full_tmpfs_during_tune(tmp_path):
    """ENOSPC itself, on a 300 kB tmpfs where this process may mount one (root)."""
    import os
    import subprocess

    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)],
            capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (the RLIMIT_FSIZE cases cover full disks)")
    try:
        out = disk / "t.h5"
        args = [_quadswarm(), "tune", str(CONFIGS / "pso_quick.yaml"), "--out", str(out), "-q"]
        r = subprocess.run(args, capture_output=True, text=True)
        assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
        assert "the disk is full (ENOSPC)" in r.stderr and "--resume" in r.stderr
        assert "Traceback" not in r.stderr and _leftovers(disk) == []
        assert sorted(p.name for p in disk.iterdir()) == ["t.h5.partial"]
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_a_failed_block_leaves_the_previous_file(tmp_path):
    import h5py

    from quadswarm_cli.results.hdf5 import atomic_h5

    out = tmp_path / "x.h5"
    with atomic_h5(out) as f:
        f.attrs["v"] = 1
    with pytest.raises(RuntimeError), atomic_h5(out) as f:
        f.attrs["v"] = 2
        raise RuntimeError("half-way")
    with h5py.File(out) as f:
        assert f.attrs["v"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.h5"]


def test_sweep_outputs_are_checked_and_locked(tmp_path, runner):
    import json
    import os
    import socket

    sweep = _write(tmp_path, f"base: {CONFIGS / 'pso_quick.yaml'}\n"
                   "set: {simulation.t_f: 0.05, pso.particles: 2, pso.steps: 1}\n",
                   name="sw.yaml")
    (tmp_path / "a_file").write_text("x")
    _refused(invoke(runner, "sweep", sweep, "--sync", "--out-dir", tmp_path / "a_file", "-q"),
             "exists and is not a directory")
    _refused(invoke(runner, "sweep", sweep, "--sync", "--out-dir", "/sys/sweeps", "-q"),
             "cannot write in /sys")
    runs = tmp_path / "runs"
    runs.mkdir()
    lock = runs / ".quadswarm.lock"
    lock.write_text(json.dumps({"pid": os.getppid(), "host": socket.gethostname(), "t": 1}))
    _refused(invoke(runner, "sweep", sweep, "--sync", "--out-dir", runs, "-q"),
             "another quadswarm run is writing this output")
    assert sorted(p.name for p in runs.iterdir()) == [".quadswarm.lock"]
    lock.unlink()
    assert invoke(runner, "sweep", sweep, "--sync", "--out-dir", runs, "-q").exit_code == 0
    assert not lock.exists() and _leftovers(runs) == []


# --- checkpoints are checked before resuming -------------------------------------------------

SMALL_TUNE = """kind: tune
pso: {particles: 4, steps: 8}
simulation: {t_f: 0.3}
seed: 3
"""


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """``(config file, partial file)`` of a run stopped after step 3 of 8."""
    from quadswarm_cli.config.loader import normalized_yaml
    from tests.conftest import run_tune

    d = tmp_path_factory.mktemp("ckpt")
    cfg_path = _write(d, SMALL_TUNE, name="small.yaml")
    cfg = loader.load(cfg_path)

    def stop(k, *_):
        if k == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tune(cfg, normalized_yaml(cfg), d / "cut.h5", on_step=stop)
    return cfg_path, d / "cut.h5.partial"


def _set_attr(group, name, value):
    group.attrs[name] = value


def _replace(f, name, data):
    del f[name]
    f.create_dataset(name, data=data)


DAMAGES = [
    # (what, edit of the h5py file, words the message must hold)
    ("dataset deleted", lambda f: f.__delitem__("history/costs"), "/history/costs"),
    ("state deleted", lambda f: f.__delitem__("checkpoint/v"), "missing keys ['v']"),
    ("group deleted", lambda f: f.__delitem__("checkpoint"), "no checkpoint in this file"),
    ("step counter edited", lambda f: _replace(f, "checkpoint/k", 7), "/checkpoint/k = 7"),
    ("step counter negative", lambda f: _replace(f, "checkpoint/k", -1), "/checkpoint/k = -1"),
    ("rows dropped", lambda f: [_replace(f, f"history/{n}", f[f"history/{n}"][:2]) for n in
                                ("positions", "costs", "best", "best_cost", "weights")],
     "does not match the history's 2 rows"),
    ("one history shorter", lambda f: _replace(f, "history/best", f["history/best"][:2]),
     "/history/best has shape (2, 8), expected (4, 8)"),
    ("state shape", lambda f: _replace(f, "checkpoint/x", f["checkpoint/x"][:2]),
     "v must have shape (2, 8)"),
    ("evaluations edited", lambda f: _replace(f, "checkpoint/evaluations", 999),
     "/checkpoint/evaluations = 999"),
    ("NaN in history", lambda f: _replace(f, "history/costs",
                                          f["history/costs"][...] * float("nan")),
     "/history/costs holds values that are not finite"),
    ("swarm edited", lambda f: _replace(f, "checkpoint/x", f["checkpoint/x"][...] + 1e-9),
     "last row of /history/positions differs"),
    ("rng state garbage", lambda f: _set_attr(f["checkpoint"], "rng_state", "{oops"),
     "rng_state"),
    ("rng state wrong", lambda f: _set_attr(f["checkpoint"], "rng_state",
                                            '{"bit_generator": "PCG64", "state": 3}'),
     "'rng_state' is not a valid RNG state"),
    ("attribute deleted", lambda f: f.attrs.__delitem__("evaluations"),
     "attribute 'evaluations' is missing"),
    ("strings for numbers", lambda f: _replace(f, "history/weights", [["a", "b", "c"]] * 4),
     "/history/weights"),
]


@pytest.mark.parametrize(("what", "damage", "words"), DAMAGES, ids=[d[0] for d in DAMAGES])
def test_damaged_checkpoint_is_refused_before_resuming(tmp_path, runner, checkpoint, what,
                                                       damage, words):
    import shutil

    import h5py

    cfg_path, partial = checkpoint
    out = tmp_path / "cut.h5"
    mine = tmp_path / "cut.h5.partial"
    shutil.copy(partial, mine)
    with h5py.File(mine, "a") as f:
        damage(f)
    before = mine.read_bytes()
    _refused(invoke(runner, "tune", cfg_path, "--out", out, "--resume", "-q"),
             "cannot resume: the checkpoint is damaged", words, "--fresh")
    assert mine.read_bytes() == before and not out.exists()
    assert _leftovers(tmp_path) == []


def test_truncated_checkpoint_is_refused_and_intact_one_resumes(tmp_path, runner, checkpoint):
    import shutil

    cfg_path, partial = checkpoint
    mine = tmp_path / "cut.h5.partial"
    mine.write_bytes(partial.read_bytes()[: partial.stat().st_size // 2])
    _refused(invoke(runner, "tune", cfg_path, "--out", tmp_path / "cut.h5", "--resume"),
             "not a readable HDF5 file")
    shutil.copy(partial, mine)
    r = invoke(runner, "tune", cfg_path, "--out", tmp_path / "cut.h5", "--resume", "-q")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.h5"]
