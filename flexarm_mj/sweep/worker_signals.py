"""Loaded by every worker of the sweep's LocalCluster (Dask ``preload``): the worker ignores SIGINT.

A Ctrl-C at a terminal reaches the whole process group — the driver and its workers. The driver
turns it into exit code 130 and one line, and closes the cluster; a worker that took it too would
cancel its event loop and print Dask's traceback on the shared stderr. Ignoring it leaves the
worker's end to its nanny (in the driver), which stops it when the cluster closes.
"""

from __future__ import annotations

import signal
import threading

if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
