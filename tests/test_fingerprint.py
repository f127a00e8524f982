"""PSO with the same seed gives the same history as before the results-layer refactor.

The fingerprints were taken from ``quadswarm tune configs/pso_quick.yaml`` at commit
13fc311 (``/pso/positions`` and ``/pso/costs`` of that file's layout): sha256 of the
arrays' bytes (float64, C order).
"""

from __future__ import annotations

import hashlib

import numpy as np

import quadswarm_cli as qs

POSITIONS = "f10327d312dc137efcb127d26bc3804929683572fbb3f3ff6701991ebf5a6804"
COSTS = "cd88201d5146bea05b0000d5829af1d00520fa1eaaa735dd36fe6af6065e75a8"


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def test_pso_quick_history_is_bit_identical_to_the_stored_fingerprint():
    result = qs.tune(qs.load_config("pso_quick"))
    assert result.history.positions.shape == (9, 8, 8)
    assert _sha(result.history.positions) == POSITIONS
    assert _sha(result.history.costs) == COSTS
