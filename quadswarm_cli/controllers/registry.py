"""The controllers by name: ``controller: {kind: NAME}`` picks one. Adding one is a
module and a line here."""

from __future__ import annotations

from quadswarm_cli.controllers.base import Controller
from quadswarm_cli.controllers.pid import PID
from quadswarm_cli.controllers.smc import SMC

CONTROLLERS: dict[str, Controller] = {
    "smc": SMC,
    "pid": PID,
}
