"""``--json``: one JSON document on stdout, strict (no NaN), for scripts."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def jsonable(value: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays to numbers and lists, paths to strings,
    non-finite floats to ``null``."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def emit(document: Mapping[str, Any]) -> None:
    """Write ``document`` as one JSON document (and a newline) on stdout."""
    sys.stdout.write(json.dumps(jsonable(document), allow_nan=False, indent=2) + "\n")
    sys.stdout.flush()


def gains_doc(gains: Any, names: Any = None) -> dict[str, float]:
    """``{k_z: ..., ...}`` in the gain order of ``names`` (the controller's; default the
    SMC's)."""
    from quadswarm_cli.flight.params import GAIN_NAMES

    names = GAIN_NAMES if names is None else names
    return {n: float(g) for n, g in zip(names, np.asarray(gains), strict=True)}
