"""Controllers as data behind one contract (:mod:`.base`), by name in :mod:`.registry`."""

from quadswarm_cli.controllers.base import Controller, Law
from quadswarm_cli.controllers.registry import CONTROLLERS

__all__ = ["CONTROLLERS", "Controller", "Law", "default_law", "law_of"]


def law_of(kind: str, settings=None) -> Law:
    """The :class:`Law` of controller ``kind`` with ``settings`` (its config section;
    default: the section's defaults)."""
    c = CONTROLLERS[kind]
    return Law(c, c.settings_of(settings if settings is not None else c.Settings()))


def default_law(boundary_layer: float = 0.0) -> Law:
    """SMC with ``phi_b = boundary_layer`` (0: ``sgn``): the thesis's law."""
    from quadswarm_cli.controllers.smc import SMC

    return Law(SMC, [float(boundary_layer)])
