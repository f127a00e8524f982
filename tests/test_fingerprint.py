"""PSO with the same seed gives the same history as before the results-layer refactor.

The fingerprint was taken from ``quadswarm tune configs/pso_quick.yaml`` at commit
13fc311 (``/pso/positions`` of that file's layout): sha256 of the array's bytes
(float64, C order). Every particle's position at every step is the whole PSO path:
it changes if one comparison of costs goes another way. The costs themselves may move
in the last bits when the flight kernel's arithmetic is reordered (the fused kernel's
angle-addition trig moves them by <= 3e-14 relative); ``tests/test_cost.py`` holds them
to the reference definition.
"""

from __future__ import annotations

import hashlib

import numpy as np

import quadswarm_cli as qs

POSITIONS = "f10327d312dc137efcb127d26bc3804929683572fbb3f3ff6701991ebf5a6804"


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def test_pso_quick_history_is_bit_identical_to_the_stored_fingerprint():
    result = qs.tune(qs.load_config("pso_quick"))
    assert result.history.positions.shape == (9, 8, 8)
    assert _sha(result.history.positions) == POSITIONS
