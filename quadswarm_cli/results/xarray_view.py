"""Result files as :class:`xarray.DataTree` (the optional ``xarray`` extra).

The files are netCDF4-compatible HDF5 (dimension scales, ``units``), so this
is ``xarray.open_datatree(..., engine="h5netcdf")``, loaded into memory.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

from quadswarm_cli.errors import QuadswarmError


class MissingExtraError(QuadswarmError):
    """An optional dependency (an extra) is not installed."""


def _xarray() -> Any:
    try:
        import h5netcdf  # noqa: F401
        import xarray as xr
    except ImportError as exc:
        raise MissingExtraError(
            f"to_xarray needs xarray and h5netcdf ({exc.name} is missing): "
            "pip install 'quadswarm[xarray]'") from None
    return xr


def open_tree(source: str | Path | IO[bytes]) -> Any:
    """The whole file as a loaded ``xarray.DataTree``."""
    xr = _xarray()
    with xr.open_datatree(source, engine="h5netcdf") as tree:
        return tree.load().copy()
