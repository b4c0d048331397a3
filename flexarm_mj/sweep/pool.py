"""Run arbitrary picklable calls on the sweep's Dask cluster: the Python-level batch entry for work
that is not a sweep point.

A sweep point (:mod:`.spec`) is one :func:`flexarm_mj.simulate` run reduced to the table's fixed
metric columns over a window. Some studies run many points whose result is something else — e.g.
a Sommerfeld voltage ramp, whose duration follows from its profile and whose result is a summary
of the binned speed–voltage curve of the whole run. :func:`map_tasks` runs such calls on the same
cluster as :func:`flexarm_mj.sweep.run` (:func:`.runner.connect`: a LocalCluster of one-thread
processes with :data:`.runner.WORKER_ENV` and :data:`.runner.WORKER_CONFIG`, or a scheduler by
address), one Dask task per call, and returns the results in the order of the calls.
"""

from __future__ import annotations

from flexarm_mj.sweep.runner import DEFAULT_TIMEOUT, connect

__all__ = ["map_tasks"]


def _call(fn, args: tuple):
    return fn(*args)


def map_tasks(fn, calls, workers: int | None = None, scheduler: str | None = None, *,
              timeout: float = DEFAULT_TIMEOUT, on_result=None) -> list:
    """``[fn(*args) for args in calls]``, each call a Dask task on the sweep's cluster.

    Parameters
    ----------
    fn : callable
        A module-level function (pickled by reference: the workers import it).
    calls : sequence of tuple
        The positional arguments of each call.
    workers : int, optional
        Processes of a new LocalCluster (default: the number of CPUs).
    scheduler : str, optional
        Address of an existing Dask scheduler instead (``tcp://host:8786``).
    timeout : float
        Seconds to wait for ``scheduler`` to answer.
    on_result : callable, optional
        Called as ``on_result(k, args, result)`` for each call ``k`` in order, as soon as it and the
        calls before it are done (progress lines).

    Returns
    -------
    list
        The results, in the order of ``calls``. An exception of a call is raised here (after the
        cluster is closed).
    """
    calls = [tuple(c) for c in calls]
    if not calls:
        return []
    client, cluster = connect(workers, scheduler, timeout)
    try:
        futs = client.map(_call, [fn] * len(calls), calls, pure=False)
        out = []
        for k, (args, fut) in enumerate(zip(calls, futs)):
            out.append(fut.result())
            if on_result is not None:
                on_result(k, args, out[-1])
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
