"""Sweeps and Monte-Carlo over arm parameters, controller options, motor fields and engine options,
on Dask distributed (a LocalCluster of processes, or a scheduler by address), resumable, into one
tidy Parquet table (see ``docs/sweeps.md``).

>>> from flexarm_mj import sweep                                  # doctest: +SKIP
>>> sweep.run("spec.toml", "out", workers=2)                      # doctest: +SKIP
>>> table = sweep.read_table("out/results.parquet")               # doctest: +SKIP
>>> sweep.map_tasks(f, [(1, 2), (3, 4)], workers=2)               # doctest: +SKIP

:func:`map_tasks` runs other picklable calls (not sweep points) on the same cluster.

The names are imported on first use (PEP 562), so that ``python -m flexarm_mj.sweep`` parses its
arguments and prints ``--help`` before Dask and PyArrow load.
"""

import importlib

#: Public name → its submodule.
_EXPORTS = {"map_tasks": "pool", "SweepReport": "runner", "run": "runner", "DISTRIBUTIONS": "spec", "Point": "spec",
            "SweepSpec": "spec", "load_spec": "spec", "parse_spec": "spec", "RESULTS": "table", "columns": "table",
            "read_table": "table"}


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *__all__})


__all__ = ["run", "SweepReport", "SweepSpec", "Point", "load_spec", "parse_spec", "DISTRIBUTIONS", "read_table",
           "columns", "RESULTS", "map_tasks"]
