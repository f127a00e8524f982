"""Vehicle parameters (Table 2.1) and the derived inertia terms (2.5)."""

from __future__ import annotations

import math
from typing import NamedTuple

#: Channel order of every ``(..., 4)`` response array.
CHANNELS: tuple[str, ...] = ("z", "phi", "theta", "psi")
#: Gain order of every ``(..., 8)`` gain array (docs/model.md section 2).
GAIN_NAMES: tuple[str, ...] = (
    "k_z", "k_phi", "k_theta", "k_psi", "c_z", "c_phi", "c_theta", "c_psi",
)
#: State component names, in order.
STATE_NAMES: tuple[str, ...] = (
    "phi", "theta", "psi", "x", "y", "z",
    "dphi", "dtheta", "dpsi", "dx", "dy", "dz",
)

# Table 2.1 of the thesis.
TABLE_2_1: dict[str, float] = {
    "m": 0.98,        # kg
    "g": 9.81,        # m/s^2
    "l": 0.17,        # m, arm length
    "Ixx": 0.01548,   # kg m^2
    "Iyy": 0.01565,   # kg m^2
    "Izz": 0.03024,   # kg m^2
    "Jr": 6e-5,       # kg m^2, rotor inertia
    "Kf": 3.13e-5,    # N s^2, thrust factor
    "Km": 3.13e-5,    # N m s^2, drag (moment) factor
}


class Vehicle(NamedTuple):
    """Plain numeric vehicle parameters, usable inside numba kernels.

    Built by :func:`make_vehicle`; the derived terms follow (2.5).
    ``om2_max`` is the square of the rotor speed limit (rad^2/s^2), ``inf`` for none.
    """

    m: float
    g: float
    l: float
    Ixx: float
    Iyy: float
    Izz: float
    Jr: float
    Kf: float
    Km: float
    om2_max: float
    a1: float
    a2: float
    a3: float
    a4: float
    a5: float
    b1: float
    b2: float
    b3: float


def make_vehicle(omega_max: float | None = None, **overrides: float) -> Vehicle:
    """Vehicle from Table 2.1, with any parameter overridden by keyword.

    Parameters
    ----------
    omega_max:
        Rotor speed limit in rad/s, or ``None`` for no upper limit (the default).
    **overrides:
        Any of ``m, g, l, Ixx, Iyy, Izz, Jr, Kf, Km``.
    """
    unknown = set(overrides) - set(TABLE_2_1)
    if unknown:
        raise ValueError(f"unknown vehicle parameters: {sorted(unknown)}")
    p = {**TABLE_2_1, **overrides}
    Ixx, Iyy, Izz, Jr, arm = p["Ixx"], p["Iyy"], p["Izz"], p["Jr"], p["l"]
    om2_max = math.inf if omega_max is None else float(omega_max) ** 2
    return Vehicle(
        m=p["m"], g=p["g"], l=arm, Ixx=Ixx, Iyy=Iyy, Izz=Izz, Jr=Jr, Kf=p["Kf"], Km=p["Km"],
        om2_max=om2_max,
        a1=(Iyy - Izz) / Ixx,  # (2.5)
        a2=Jr / Ixx,
        a3=(Izz - Ixx) / Iyy,
        a4=Jr / Iyy,
        a5=(Ixx - Iyy) / Izz,
        b1=arm / Ixx,
        b2=arm / Iyy,
        b3=1.0 / Izz,
    )
