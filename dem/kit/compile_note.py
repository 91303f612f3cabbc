"""One line before Numba compiles the DEM kernels, so that a first run that sits silent
for a minute or two says why. The kernels are cached on disk (``cache=True``) after the
first compilation; later processes load them in about a second."""
from __future__ import annotations

import os
from pathlib import Path

from .log import LOG

#: measured: compiling every kernel a lab test and a pile run use, 2 cores (README)
FIRST_COMPILE_S = "1-3 minutes"

_announced = False


def kernel_cache_is_warm() -> bool:
    """Whether Numba has cached kernels of ``dem/kernels.py`` (index files ``kernels.*.nbi``
    in its cache folder: ``$NUMBA_CACHE_DIR`` or ``dem/__pycache__``)."""
    here = Path(__file__).resolve().parent
    custom = os.environ.get("NUMBA_CACHE_DIR")
    folders = [Path(custom)] if custom else [here / "__pycache__"]
    for folder in folders:
        pattern = "**/kernels.*.nbi" if custom else "kernels.*.nbi"
        if folder.is_dir() and next(folder.glob(pattern), None) is not None:
            return True
    return False


def announce_compilation() -> None:
    """Log once per process that the kernels are being compiled, when no cache exists."""
    global _announced
    if _announced:
        return
    _announced = True
    if not kernel_cache_is_warm():
        LOG.info(f"compiling the DEM kernels (Numba), about {FIRST_COMPILE_S} the first "
                 "time on 2 cores; cached for later runs")
