"""Compare result files dataset by dataset and attribute by attribute, timings aside."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

#: Root attributes that hold wall-clock facts, not results.
TIMING_ATTRS = {"created", "started", "finished", "elapsed_s", "sessions"}
#: HDF5 dimension-scale bookkeeping: object references, compared as the dimension names
SCALE_ATTRS = {"DIMENSION_LIST", "REFERENCE_LIST"}


def contents(path: Path, skip_prefix: str | None = None) -> dict[str, object]:
    """Every dataset and attribute of a file, timings (and root attributes starting with
    ``skip_prefix``) aside."""
    out: dict[str, object] = {}
    with h5py.File(path) as f:
        for k, v in f.attrs.items():
            if k in TIMING_ATTRS or (skip_prefix and k.startswith(skip_prefix)):
                continue
            out["@" + k] = v

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[...]
                out[f"{name}@dims"] = [[s.name for s in d.values()] for d in obj.dims]
            for k, v in obj.attrs.items():
                if k not in SCALE_ATTRS:
                    out[f"{name}@{k}"] = v

        f.visititems(visit)
    return out


def assert_same(a: dict, b: dict) -> None:
    """Same keys, and every value equal bit for bit."""
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
