"""Defaults of the tuning problem, defined once: every layer (config models,
:class:`~quadswarm_cli.tuning.cost.CostSettings`, reports) takes them from here.

* :data:`GAIN_LOWER`, :data:`GAIN_UPPER`: the PSO search box of Tables 2.2/2.3,
  in :data:`~quadswarm_cli.flight.params.GAIN_NAMES` order;
* :data:`ALPHA`: weights of cost (3.3) per term and channel ``[z, phi, theta,
  psi]``: 1 / (the mean term of the three Table 3.1 gain sets, coupled, sgn,
  dt = 1 ms), two significant figures, so that each weighted term is of order
  one for the thesis's gains; :data:`ALPHA_MSE`: weights of (3.5).
"""

from __future__ import annotations

GAIN_LOWER: tuple[float, ...] = (0.0542, 0.0542, 0.0542, 0.0542, 0.05, 0.05, 0.05, 0.05)
GAIN_UPPER: tuple[float, ...] = (200.0, 30.0, 30.0, 30.0, 10.0, 10.0, 10.0, 10.0)

ALPHA: dict[str, tuple[float, float, float, float]] = {
    "tau": (3.1, 2.0, 1.8, 1.9),
    "E": (92.0, 1200.0, 350.0, 750.0),
    "T": (7.6, 36.0, 33.0, 26.0),
    "W": (0.00024, 0.066, 0.088, 0.24),
    "V": (0.0004, 0.066, 0.087, 0.24),
}
ALPHA_MSE: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
