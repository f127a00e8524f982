"""The ``quadswarm`` command line: parse, load config, call a runner, render. No maths."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console

from quadswarm_cli import __version__
from quadswarm_cli.errors import QuadswarmError

app = typer.Typer(
    name="quadswarm",
    help="Quadcopter SMC tuning by PSO and APF-SMC swarms (McCormack, UNH 2019).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Throughput benchmarks; JSON under results/bench/.",
                        no_args_is_help=True)
app.add_typer(bench_app, name="bench")

err_console = Console(stderr=True)
F = TypeVar("F", bound=Callable[..., Any])

ConfigArg = Annotated[Path, typer.Argument(help="Experiment YAML file.", show_default=False)]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a config key: key.path=value (repeatable)."),
]
OutOpt = Annotated[
    Path | None,
    typer.Option("--out", help="Result file (default: output.path or results/<stem>.h5)."),
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")]


def reports_errors(fn: F) -> F:
    """Turn quadswarm errors into one message on stderr and their exit code (2)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except QuadswarmError as exc:
            err_console.print(f"[bold red]error:[/bold red] {exc}", highlight=False,
                              markup=True, soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None

    return wrapper  # type: ignore[return-value]


def _output_path(config: Path, cfg: Any, out: Path | None) -> Path:
    if out is not None:
        return out
    if getattr(cfg, "output", None) is not None and cfg.output.path:
        return Path(cfg.output.path)
    return Path("results") / f"{config.stem}.h5"


def _load(config: Path, overrides: list[str] | None, kind: str | None = None) -> Any:
    from quadswarm_cli.config import loader
    from quadswarm_cli.errors import ConfigError

    cfg = loader.load(config, overrides or [])
    if kind is not None and cfg.kind != kind:
        raise ConfigError(f"kind is {cfg.kind!r}; this command runs kind: {kind}",
                          path="kind", source=str(config))
    return cfg


@app.command()
def version() -> None:
    """Print the quadswarm version."""
    typer.echo(__version__)


@app.command()
@reports_errors
def validate(config: ConfigArg, set_: SetOpt = None) -> None:
    """Validate any experiment YAML; print it normalised (every default filled in)."""
    from quadswarm_cli.config.loader import normalized_yaml

    cfg = _load(config, set_)
    sys.stdout.write(normalized_yaml(cfg))


@app.command()
@reports_errors
def simulate(config: ConfigArg, set_: SetOpt = None, out: OutOpt = None,
             quiet: QuietOpt = False) -> None:
    """Fly one gain set through the step and sine tests; print the cost; write HDF5."""
    from quadswarm_cli.config.loader import normalized_yaml
    from quadswarm_cli.report.console import console, cost_table, raw_terms_table
    from quadswarm_cli.runners.simulate import run_simulate

    cfg = _load(config, set_, "simulate")
    path = _output_path(config, cfg, out)
    outcome = run_simulate(cfg, normalized_yaml(cfg), path)
    con = console(quiet)
    con.print(raw_terms_table(outcome.evaluation))
    con.print(cost_table(outcome.evaluation))
    con.print(f"wrote {path} ({outcome.elapsed_s:.2f} s)")


@app.command()
@reports_errors
def tune(
    config: ConfigArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the run checkpointed in <out>.partial.")] = False,
    fresh: Annotated[bool, typer.Option(
        "--fresh", help="Discard an existing <out>.partial and start again.")] = False,
    quiet: QuietOpt = False,
) -> None:
    """Tune the SMC gains by PSO (or the DE baseline); checkpointed, resumable."""
    from quadswarm_cli.config.loader import normalized_yaml
    from quadswarm_cli.report.console import console, cost_table, gains_table
    from quadswarm_cli.report.progress import StepProgress
    from quadswarm_cli.runners.tune import run_tune

    cfg = _load(config, set_, "tune")
    path = _output_path(config, cfg, out)
    con = console(quiet)
    label = f"{cfg.optimizer} {cfg.pso.particles}x{cfg.pso.steps}"
    try:
        with StepProgress(label, quiet, con) as progress:
            outcome = run_tune(cfg, normalized_yaml(cfg), path, resume=resume, fresh=fresh,
                               on_step=progress.update)
    except KeyboardInterrupt:
        err_console.print(f"interrupted: the last finished step is in {path}.partial; "
                          f"continue with: quadswarm tune {config} --resume")
        raise typer.Exit(130) from None
    con.print(gains_table({"best": outcome.best_gains}, title=f"Best gains ({label})"))
    con.print(cost_table(outcome.best))
    con.print(f"{outcome.evaluations} evaluations, {outcome.simulations} flights in "
              f"{outcome.elapsed_s:.2f} s; wrote {path}")


@app.command()
@reports_errors
def tables(
    results_dir: Annotated[Path, typer.Argument(help="Where the tune files are.")] = Path(
        "results"),
    out_dir: Annotated[Path | None, typer.Option(
        help="Where Markdown/CSV go (default: RESULTS_DIR/tables).")] = None,
    quiet: QuietOpt = False,
) -> None:
    """Regenerate Tables 3.1-3.3 from tune files, beside the thesis's numbers."""
    from rich.table import Table

    from quadswarm_cli.report import thesis
    from quadswarm_cli.report.console import console
    from quadswarm_cli.runners.tables import (
        HEADER,
        collect,
        write_sweep_summaries,
        write_tables,
    )
    from quadswarm_cli.sweep.display import summary_table

    summaries = collect(results_dir)
    target = out_dir or results_dir / "tables"
    written = write_tables(summaries, target)
    sweeps = write_sweep_summaries(results_dir)
    con = console(quiet)
    for sweep_dir, sweep_rows in sweeps.items():
        con.print(summary_table(sweep_rows, title=f"Sweep {sweep_dir.name}: mean ± std "
                                                  "over seeds"))
        con.print(f"wrote {sweep_dir}/sweep_summary.md and .csv")
    if not written:
        if not sweeps:
            con.print(f"no finished tune files under {results_dir}; run e.g. make reproduce")
        return
    for table, rows in written.items():
        t = Table(title=thesis.TABLE_TITLES[table])
        for h in HEADER:
            t.add_column(h, justify="left" if h in ("run", "source") else "right")
        for r in rows:
            t.add_row(*r, style="dim" if r[1] == "thesis" else None)
        con.print(t)
    con.print(f"wrote {len(written)} table(s) as Markdown and CSV under {target}")


@app.command()
@reports_errors
def show(
    file: Annotated[Path, typer.Argument(help="A quadswarm result file (.h5).")],
    partial: Annotated[bool, typer.Option(
        "--partial", help="Allow a partial (unfinished) file.")] = False,
) -> None:
    """Summarise any result file: attributes, datasets, costs, metrics."""
    from quadswarm_cli.report.console import console, kv_table
    from quadswarm_cli.runners.show import summarize

    con = console()
    for title, items in summarize(file, partial_ok=partial).items():
        con.print(kv_table(items, title=title))


@app.command()
@reports_errors
def swarm(config: ConfigArg, set_: SetOpt = None, out: OutOpt = None,
          quiet: QuietOpt = False) -> None:
    """Run an APF-SMC swarm (kind: swarm); print metrics; check expect:, exit 1 if unmet."""
    from quadswarm_cli.config.loader import normalized_yaml
    from quadswarm_cli.report.console import console, kv_table
    from quadswarm_cli.report.progress import StepProgress
    from quadswarm_cli.runners.swarm import run_swarm

    cfg = _load(config, set_, "swarm")
    path = _output_path(config, cfg, out)
    con = console(quiet)
    label = f"swarm {config.stem}"
    with StepProgress(label, quiet, con, optimizer=False) as progress:
        outcome = run_swarm(cfg, normalized_yaml(cfg), path, on_progress=progress.update)
    con.print(kv_table({k: (f"{v:.4g}" if isinstance(v, float) else v)
                        for k, v in outcome.summary.items()}, title="Swarm metrics"))
    if outcome.checks:
        con.print(kv_table({c.name: f"{'ok' if c.ok else 'FAILED'}: expected {c.expected}, "
                            f"measured {c.measured}" for c in outcome.checks},
                           title="Expectations"))
    con.print(f"{outcome.elapsed_s:.2f} s; wrote {path}")
    if not outcome.ok:
        err_console.print("error: expectations not met (see above)")
        raise typer.Exit(1)


FormatOpt = Annotated[str, typer.Option("--format", help="png, pdf or svg.")]


@app.command()
@reports_errors
def plot(
    file: Annotated[Path, typer.Argument(help="A quadswarm result file (.h5).")],
    out: Annotated[Path, typer.Option("--out", help="Directory for the figures.")] = Path(
        "results/figures"),
    fmt: FormatOpt = "png",
    partial: Annotated[bool, typer.Option(
        "--partial", help="Plot a partial (unfinished) tune file, labelled so.")] = False,
    animate: Annotated[bool, typer.Option(
        "--animate", help="Also write an animated GIF of a swarm run.")] = False,
    quiet: QuietOpt = False,
) -> None:
    """Draw every figure that fits the file's kind (tune, simulate, swarm)."""
    from quadswarm_cli.report.console import console
    from quadswarm_cli.runners.plot import plot_file

    written = plot_file(file, out, fmt=fmt, partial_ok=partial, animate=animate)
    con = console(quiet)
    for p in written:
        con.print(f"wrote {p}")


@app.command("plot-apf")
@reports_errors
def plot_apf(
    config: ConfigArg,
    set_: SetOpt = None,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Figure file (default results/figures/<stem>_fig4.2_apf).")] = None,
    fmt: FormatOpt = "png",
) -> None:
    """The potential along one axis for one agent and one node (Fig 4.2), de marked."""
    from quadswarm_cli.runners.plot_apf import plot_apf as run

    cfg = _load(config, set_, "swarm")
    target = out or Path("results/figures") / f"{config.stem}_fig4.2_apf"
    typer.echo(f"wrote {run(cfg, target, fmt)}")


@app.command()
@reports_errors
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep YAML file.", show_default=False)],
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="List the runs (hash, overrides, seed); run and write nothing.")] = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out-dir", help="Where the runs go (default: results/sweeps/<name>).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", envvar="DASK_SCHEDULER_ADDRESS",
        help="Run on an existing Dask cluster, e.g. tcp://HOST:8786.")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Worker processes of the local cluster (default: cores).")] = None,
    sync: Annotated[bool, typer.Option(
        "--sync", help="Run in this process, one run after another (no Dask).")] = False,
    quiet: QuietOpt = False,
) -> None:
    """Run a grid of configs x seeds over Dask; resumable; runs.csv and a summary."""
    from quadswarm_cli.report.console import console
    from quadswarm_cli.runners.sweep import default_sweep_dir, run_states, run_sweep
    from quadswarm_cli.sweep.aggregate import aggregate_sweep
    from quadswarm_cli.sweep.display import (
        SweepProgress,
        failures_table,
        plan_table,
        summary_table,
    )
    from quadswarm_cli.sweep.spec import load_sweep

    plan = load_sweep(sweep_file)
    target = out_dir or default_sweep_dir(plan)
    con = console(quiet)
    if dry_run:
        con.print(plan_table(plan, run_states(plan, target)))
        dropped = f"; {plan.duplicates} duplicate(s) dropped" if plan.duplicates else ""
        con.print(f"{len(plan.runs)} runs into {target}{dropped}; nothing written")
        return
    try:
        with SweepProgress(f"sweep {plan.name}", quiet, con) as progress:
            outcome = run_sweep(plan, target, engine="local-sync" if sync else "dask",
                                scheduler=scheduler, workers=workers,
                                on_event=progress.update)
    except KeyboardInterrupt:
        err_console.print(f"interrupted: finished runs are kept in {target}; run the same "
                          f"command again to resume: quadswarm sweep {sweep_file}")
        raise typer.Exit(130) from None
    if outcome.done + outcome.skipped:
        con.print(summary_table(aggregate_sweep(outcome.sweep_dir),
                                title=f"Sweep {plan.name}: mean ± std over seeds"))
    con.print(f"{outcome.total} runs: {outcome.done} done now, {outcome.skipped} already "
              f"done, {len(outcome.failed)} failed ({outcome.elapsed_s:.1f} s on "
              f"{outcome.engine}); wrote {outcome.index}")
    if outcome.failed:
        err_console.print(failures_table(outcome.failed))
        raise typer.Exit(1)


@bench_app.command("flight")
@reports_errors
def bench_flight(
    batch: Annotated[int, typer.Option(min=1, help="Vehicles per batch.")] = 240,
    t_f: Annotated[float, typer.Option(min=0.01, help="Seconds simulated per timed call.")] = 2.0,
    repeats: Annotated[int, typer.Option(min=1, help="Timed calls (median).")] = 15,
    out_dir: Annotated[Path, typer.Option(help="Where the JSON goes.")] = Path("results/bench"),
) -> None:
    """Closed-loop flight throughput: numba kernel vs numpy reference."""
    from quadswarm_cli.report.console import console, kv_table
    from quadswarm_cli.runners.bench import bench_flight as run
    from quadswarm_cli.runners.bench import write_bench

    result = run(batch=batch, t_f=t_f, repeats=repeats)
    path = write_bench(result, out_dir)
    shown = {k: (f"{v:,.1f}" if isinstance(v, float) else v) for k, v in result.items()
             if not isinstance(v, (list, dict))}
    console().print(kv_table(shown, title="bench flight"))
    console().print(f"wrote {path}")


@bench_app.command("tune")
@reports_errors
def bench_tune(
    config: Annotated[Path | None, typer.Argument(
        help="A tune config (default configs/pso_30x100.yaml).")] = None,
    repeats: Annotated[int, typer.Option(min=1, help="Timed runs (median).")] = 3,
    out_dir: Annotated[Path, typer.Option(help="Where the JSON goes.")] = Path("results/bench"),
) -> None:
    """Tuning end to end vs the time in the flight kernel: pipeline efficiency."""
    from quadswarm_cli.report.console import console, kv_table
    from quadswarm_cli.runners.bench import bench_tune as run
    from quadswarm_cli.runners.bench import write_bench

    result = run(config=config, repeats=repeats)
    path = write_bench(result, out_dir)
    shown = {k: (f"{v:,.3f}" if isinstance(v, float) else v) for k, v in result.items()
             if not isinstance(v, (list, dict))}
    console().print(kv_table(shown, title="bench tune"))
    console().print(f"wrote {path}")


@bench_app.command("swarm")
@reports_errors
def bench_swarm(
    sparse_t_f: Annotated[float, typer.Option(
        min=0.1, help="Seconds simulated for the 10,000-agent case.")] = 10.0,
    out_dir: Annotated[Path, typer.Option(help="Where the JSON goes.")] = Path("results/bench"),
) -> None:
    """Swarm throughput: 1,000 agents all-pairs, 10,000 with a radius, failure.yaml."""
    from quadswarm_cli.report.console import console, kv_table
    from quadswarm_cli.runners.bench import bench_swarm as run
    from quadswarm_cli.runners.bench import write_bench

    result = run(sparse_t_f=sparse_t_f)
    path = write_bench(result, out_dir)
    for case in ("dense", "sparse", "failure_yaml"):
        console().print(kv_table({k: (f"{v:,.3g}" if isinstance(v, float) else v)
                                  for k, v in result[case].items()}, title=f"bench swarm: {case}"))
    console().print(f"wrote {path}")


@bench_app.command("sweep")
@reports_errors
def bench_sweep_cmd(
    workers: Annotated[int, typer.Option(min=1, help="Local-cluster worker processes.")] = 2,
    seeds: Annotated[int, typer.Option(min=1, help="Seeds per thesis configuration.")] = 2,
    t_f: Annotated[float, typer.Option(min=0.01, help="Seconds of each test flight.")] = 2.0,
    steps_divisor: Annotated[int, typer.Option(
        min=1, help="The thesis's kf divided by this.")] = 10,
    repeats: Annotated[int, typer.Option(
        min=1, help="Alternating serial/parallel passes (best times kept).")] = 3,
    out_dir: Annotated[Path, typer.Option(help="Where the JSON goes.")] = Path("results/bench"),
) -> None:
    """Sweep throughput: the nine thesis configs (shortened) on a local cluster vs serial."""
    from quadswarm_cli.report.console import console, kv_table
    from quadswarm_cli.runners.bench import write_bench
    from quadswarm_cli.runners.sweep import bench_sweep

    result = bench_sweep(workers=workers, seeds=seeds, t_f=t_f, steps_divisor=steps_divisor,
                         repeats=repeats)
    path = write_bench(result, out_dir)
    shown = {k: (f"{v:,.3f}" if isinstance(v, float) else v) for k, v in result.items()
             if not isinstance(v, (list, dict))}
    console().print(kv_table(shown, title="bench sweep"))
    console().print(f"wrote {path}")


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
