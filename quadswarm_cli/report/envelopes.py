"""The figure of an evaluation: step-response envelopes over an ensemble's members.

Built without pyplot, like :mod:`quadswarm_cli.report.figures` (matplotlib is
imported inside the function).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from quadswarm_cli.report.figures import CHANNEL_LABELS, TIME_LABEL

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def envelope_figure(time: np.ndarray, envelope: np.ndarray, y_d: np.ndarray,
                    labels: Sequence[str]) -> Figure:
    """One panel per channel: for each gain set the band between the 5th and 95th
    percentile of the members' step responses and the median line; the command dashed.

    ``time (T,)`` s, ``envelope (S, 3, T, 4)`` (percentiles 5, 50, 95), ``y_d (T, 4)``.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    colors = [f"C{i % 10}" for i in range(len(labels))]
    for c, ax in enumerate(axes.flat):
        ax.plot(time, y_d[:, c], "k--", lw=0.8, label="command")
        for i, label in enumerate(labels):
            ax.fill_between(time, envelope[i, 0, :, c], envelope[i, 2, :, c],
                            color=colors[i], alpha=0.25, lw=0)
            ax.plot(time, envelope[i, 1, :, c], color=colors[i], lw=1.0, label=label)
        ax.set_ylabel(CHANNEL_LABELS[c])
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel(TIME_LABEL)
    axes.flat[0].legend(fontsize=7, loc="lower right")
    fig.suptitle("step responses over the ensemble: median and 5-95 % band")
    return fig
