"""Facts about where this process runs: recorded with benchmarks and with sweep runs."""

from __future__ import annotations

import os
import platform


def machine_facts() -> dict[str, object]:
    """Host, process, cores, and the versions that decide the numbers (Python, numpy,
    numba, quadswarm), with the threads numba's kernels use here."""
    import numba
    import numpy as np

    from quadswarm_cli import __version__

    return {"host": platform.node(), "pid": os.getpid(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "numba_threads": numba.get_num_threads(),
            "quadswarm_version": __version__}
