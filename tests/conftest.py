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
