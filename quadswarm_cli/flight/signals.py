"""Test signals (docs/model.md section 3): unit steps and sines per channel.

A *reference table* ``(G, T, 4, 3)`` holds, for each of G signal sets and
every sample, the desired value, rate and acceleration of each channel
``[z, phi, theta, psi]``. Vehicles point into it with a group index, so a
batch of thousands of vehicles flies a handful of distinct signals without
recomputing them.

Modes
-----
coupled
    All four channels are commanded at once: one step set and one sine set.
decoupled
    One channel at a time, the others held at 0: four step sets, four sine sets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Mode = Literal["coupled", "decoupled"]
Test = Literal["step", "sine"]


@dataclass(frozen=True)
class SignalSpec:
    """Amplitudes and frequency of the test signals (units: m for z, rad otherwise)."""

    step_amplitude: float = 1.0
    sine_amplitude: float = 1.0
    sine_omega: float = 1.0  # rad/s


def reference(test: Test, active: np.ndarray, spec: SignalSpec, time: np.ndarray) -> np.ndarray:
    """Reference ``(T, 4, 3)`` of one signal set.

    Parameters
    ----------
    test : "step" or "sine"
    active : (4,) bool
        Which channels are commanded; the others are held at 0.
    spec : SignalSpec
    time : (T,) s
    """
    t = np.asarray(time, dtype=np.float64)[:, None]
    on = np.asarray(active, dtype=np.float64)[None, :]
    ref = np.zeros((t.shape[0], 4, 3))
    if test == "step":
        ref[:, :, 0] = spec.step_amplitude * on
    else:
        a, w = spec.sine_amplitude, spec.sine_omega
        ref[:, :, 0] = a * np.sin(w * t) * on
        ref[:, :, 1] = a * w * np.cos(w * t) * on
        ref[:, :, 2] = -a * w * w * np.sin(w * t) * on
    return ref


def signal_sets(mode: Mode) -> list[tuple[Test, np.ndarray]]:
    """The (test, active channels) pairs a gain set is flown through, in table order.

    Coupled: ``[step all, sine all]``; decoupled: ``[step z, step phi, step theta,
    step psi, sine z, ...]``. This order is the group index used by
    :func:`quadswarm_cli.flight.simulate.fly`.
    """
    if mode == "coupled":
        return [("step", np.ones(4, bool)), ("sine", np.ones(4, bool))]
    eye = np.eye(4, dtype=bool)
    return [(test, eye[c]) for test in ("step", "sine") for c in range(4)]


def reference_table(mode: Mode, spec: SignalSpec, time: np.ndarray) -> np.ndarray:
    """All signal sets of a mode stacked: ``(G, T, 4, 3)`` with G = 2 or 8."""
    return np.stack([reference(test, active, spec, time) for test, active in signal_sets(mode)])
