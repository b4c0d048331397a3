"""Sweeps and Monte-Carlo over arm parameters, controller options, motor fields and engine options,
on Dask distributed (a LocalCluster of processes, or a scheduler by address), resumable, into one
tidy Parquet table (see ``docs/sweeps.md``).

>>> from flexarm_mj import sweep                                  # doctest: +SKIP
>>> sweep.run("spec.toml", "out", workers=2)                      # doctest: +SKIP
>>> table = sweep.read_table("out/results.parquet")               # doctest: +SKIP
>>> sweep.map_tasks(f, [(1, 2), (3, 4)], workers=2)               # doctest: +SKIP

:func:`map_tasks` runs other picklable calls (not sweep points) on the same cluster.
"""

from .pool import map_tasks
from .runner import SweepReport, run
from .spec import DISTRIBUTIONS, Point, SweepSpec, load_spec, parse_spec
from .table import RESULTS, columns, read_table

__all__ = ["run", "SweepReport", "SweepSpec", "Point", "load_spec", "parse_spec", "DISTRIBUTIONS", "read_table",
           "columns", "RESULTS", "map_tasks"]
