"""Shared fixtures: the CLI runner with a fixed terminal width, thesis gains."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

#: Table 3.1 coupled gain sets (N, kf) -> gains in docs/model.md order.
THESIS_COUPLED = {
    (10, 100): [142.19, 18.33, 11.17, 11.11, 3.14, 2.59, 2.50, 2.33],
    (100, 10): [116.03, 15.37, 7.17, 15.34, 3.61, 2.28, 2.04, 2.15],
    (30, 100): [139.8, 16.09, 18.91, 15.15, 2.84, 2.35, 2.42, 2.20],
}


@pytest.fixture
def thesis_gains() -> np.ndarray:
    return np.array(THESIS_COUPLED[(30, 100)])


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner(env={"COLUMNS": "120", "TERM": "dumb", "NO_COLOR": "1"})


def invoke(runner: CliRunner, *args: str):
    from quadswarm_cli.cli import app

    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def run_tune(cfg, config_yaml=None, out=None, on_step=None, **options):
    """What ``quadswarm tune`` does: tune checkpointed in ``<out>.partial``, save ``out``."""
    from quadswarm_cli.api import tune
    from quadswarm_cli.results import partial_path

    result = tune(cfg, checkpoint=partial_path(out), progress=on_step, **options)
    result.save(out)
    return result


def run_swarm(cfg, config_yaml=None, out=None):
    """What ``quadswarm swarm`` does: run, save ``out``."""
    from quadswarm_cli.api import swarm

    result = swarm(cfg)
    result.save(out)
    return result
