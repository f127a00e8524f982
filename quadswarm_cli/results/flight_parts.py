"""Groups that simulate and tune files share: a cost breakdown and test responses.

``<group>/cost``: attributes ``total``, ``diverged`` (0/1); coordinate ``term``;
``weighted (term, channel)``, ``raw (term, channel)``, ``settled (channel)``.
``<group>/response/<test>``: coordinate ``time (T,)`` s; ``y``, ``y_d (time,
channel)``; ``u (time, input)``. The ``channel``, ``input`` and ``gain``
coordinates live at the file's root (:func:`root_labels`).
"""

from __future__ import annotations

import h5py
import numpy as np

from quadswarm_cli.flight.params import GAIN_NAMES
from quadswarm_cli.results import schema
from quadswarm_cli.results.types import Cost, Response

#: units of the gains, in GAIN_NAMES order (from s' = -k sgn(s), s = c e + e')
GAIN_UNITS = ("k_z m/s^2; k_phi, k_theta, k_psi rad/s^2; c_z, c_phi, c_theta, c_psi 1/s")
TERM_UNITS = ("tau s; E m (z) or rad; T m s (z) or rad s; W, V N s (z) or N m s; "
              "mse m^2 (z) or rad^2")


def root_labels(f: h5py.File) -> None:
    """The ``gain``, ``channel`` and ``input`` coordinates of a flight file."""
    schema.labels(f, "gain", GAIN_NAMES, "controller gain")
    schema.labels(f, "channel")
    schema.labels(f, "input")


def write_cost(group: h5py.Group, cost: Cost) -> None:
    g = group.create_group("cost")
    schema.write_attrs(g, {"total": float(cost.total), "diverged": bool(cost.diverged)})
    schema.labels(g, "term", cost.terms, "cost term")
    schema.variable(g, "weighted", np.array([cost.weighted[t] for t in cost.terms]),
                    ("term", "channel"), "1", "weighted term (what J sums)")
    schema.variable(g, "raw", np.array([cost.raw[t] for t in cost.terms]),
                    ("term", "channel"), TERM_UNITS, "unweighted metric")
    schema.variable(g, "settled", cost.settled, ("channel",), "1",
                    "step response settled (1) or not (0)")


def read_cost(g: h5py.Group) -> Cost:
    terms = tuple(schema.strings(g["term"]))
    weighted, raw = g["weighted"][...], g["raw"][...]
    return Cost(total=float(g.attrs["total"]), diverged=bool(g.attrs["diverged"]),
                settled=g["settled"][...].astype(bool),
                weighted={t: weighted[i] for i, t in enumerate(terms)},
                raw={t: raw[i] for i, t in enumerate(terms)})


def write_responses(group: h5py.Group, responses: dict[str, Response]) -> None:
    g = group.create_group("response")
    for test, r in responses.items():
        t = g.create_group(test)
        schema.coordinate(t, "time", r.time, "s", "time")
        schema.variable(t, "y", r.y, ("time", "channel"), schema.CHANNEL_UNITS, "response",
                        compress=True)
        schema.variable(t, "u", r.u, ("time", "input"), schema.INPUT_UNITS,
                        "applied input (held over each step)", compress=True)
        schema.variable(t, "y_d", r.y_d, ("time", "channel"), schema.CHANNEL_UNITS,
                        "command", compress=True)


def read_responses(g: h5py.Group) -> dict[str, Response]:
    order = [t for t in ("step", "sine") if t in g] + sorted(
        t for t in g if t not in ("step", "sine"))
    return {t: Response(g[t]["time"][...], g[t]["y"][...], g[t]["u"][...], g[t]["y_d"][...])
            for t in order}
