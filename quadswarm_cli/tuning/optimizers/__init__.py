"""Optimizers behind one ask/tell protocol (:mod:`.base`), by name in :mod:`.registry`."""

from quadswarm_cli.tuning.optimizers.base import Generation, Optimizer, Problem, generations
from quadswarm_cli.tuning.optimizers.registry import OPTIMIZERS

__all__ = ["OPTIMIZERS", "Generation", "Optimizer", "Problem", "generations"]
