"""Test-session settings shared by every test file.

Bytecode is cached for the test session even where ``PYTHONDONTWRITEBYTECODE`` is set (this machine's
environment sets it): without a cache each xdist worker re-runs pytest's assertion rewriting of every
test module at collection, and every subprocess a test starts (``python -m flexarm_mj …``) compiles
the package's modules again (~0.3 s of CPU each). Measured with ``pytest -n 0 --collect-only``:
8.5 s of CPU without the cache, 4.2 s with it (per xdist worker: both workers collect every file).
The cache is Python's usual ``__pycache__`` next to each source (git-ignored). Nothing a test checks
depends on it: a stale entry is never used (Python and pytest compare each cached file with its
source's size and modification time).
"""

import os
import sys

sys.dont_write_bytecode = False
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)      # the subprocesses that tests start

# One BLAS thread per test process (as the sweep's workers, flexarm_mj.sweep.runner.WORKER_ENV): the
# suite runs a process per core (pytest-xdist -n 2), so a second OpenBLAS thread per process only
# competes with the other worker (measured on tests/test_lab_integral.py under load: 23.0 -> 18.4 s
# of CPU, the same wall time). Set before any test module imports numpy; an explicit setting wins.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
