"""The tidy result table: atomic chunk files as points finish, merged into ``results.parquet``.

Columns (one row per point, in the sweep's point order):

==============  =========  ==============================================================
column          type       meaning [unit]
==============  =========  ==============================================================
point           int64      index of the point in the sweep
sample          int64      Monte-Carlo draw 0 … n−1 (−1 without ``[random]``)
<inputs>        float64    each ``[grid]``/``[random]`` key, named as in the spec, SI units
                or string  (a string column for non-numeric settings such as ``gain``)
noise_seed      int64      the point's derived ``lab`` noise seed (−1: no noise), only when the
                           spec derives them (:mod:`flexarm_mj.sweep.montecarlo`)
status          string     ``ok``, ``unstable`` (the run diverged) or ``error`` (message kept)
message         string     first line of the failure ("" when ok)
e1 … e8         float64    signed highest error x̃ − x in the window [rad, rad/s]
iae1 … iae8     float64    ∫|e| dt over the window [rad·s, rad]
peak_i1, _i2    float64    max |i| of motor 1, 2 over the run [A]
wall_s          float64    wall time of the run on its worker [s]
peak_V1, _V2    float64    max |V| of motor 1, 2 over the run [V] (NaN without voltages)
i_max1 … V_max2 float64    the run's drive limits per motor [A], [V] (NaN without a drive)
key             string     content hash of the point's full settings (package version included)
==============  =========  ==============================================================
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from flexarm_mj.model.fileio import TMP_PREFIX, atomic_path
from flexarm_mj.sweep.keys import METRICS
from flexarm_mj.sweep.montecarlo import NOISE_SEED

__all__ = ["RESULTS", "CHUNKS", "LOST", "columns", "write_chunk", "stored_rows", "is_lost", "merge", "remove_chunks", "read_table",
           "schema"]

#: File name of the merged table inside the output folder.
RESULTS = "results.parquet"
#: Sub-folder of the chunk files.
CHUNKS = "chunks"


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values)


def schema(spec):
    """The pyarrow schema of the table of ``spec`` (input columns typed from the spec's values)."""
    import pyarrow as pa

    cols = [("point", pa.int64()), ("sample", pa.int64())]
    for k in spec.inputs:
        if k == NOISE_SEED:           # the derived noise seed of each point (flexarm_mj.sweep.montecarlo)
            cols.append((k, pa.int64()))
            continue
        numeric = k in spec.random or _numeric(spec.grid[k])
        cols.append((k, pa.float64() if numeric else pa.string()))
    cols += [("status", pa.string()), ("message", pa.string())]
    cols += [(m, pa.float64()) for m in METRICS] + [("key", pa.string())]
    return pa.schema(cols)


def columns(spec) -> list[str]:
    """Column names of the table of ``spec``, in order."""
    return schema(spec).names


def _to_table(spec, rows: list[dict]):
    import pyarrow as pa

    sch = schema(spec)
    data = {}
    for f in sch:
        vals = [r[f.name] for r in rows]
        if pa.types.is_string(f.type):
            vals = [str(v) for v in vals]
        data[f.name] = pa.array(vals, type=f.type)
    return pa.Table.from_pydict(data, schema=sch)


def _row(point, result: dict) -> dict:
    return {"point": point.index, "sample": point.sample, **point.inputs, **result, "key": point.key}


def write_chunk(out: Path, results: list[dict], tag: str) -> Path:
    """Write the results of finished points to ``out/chunks/<tag>.json`` (temporary name, then rename).

    A chunk holds what a row needs beyond the spec: per point ``key``, ``status``, ``message`` and
    the metrics (JSON; floats round-trip exactly, NaN included). It is ~1 ms cheaper per write than
    a Parquet file, on the driver that the scheduler of a local cluster shares. The inputs of a row
    come from the spec at the merge.
    """
    import json

    keep = ("key", "status", "message", *METRICS)
    rows = [{k: r[k] for k in keep} for r in results]
    path = Path(out) / CHUNKS / f"{tag}.json"
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(rows, separators=(",", ":")))
    return path


def _chunk_files(out: Path) -> list[Path]:
    d = Path(out) / CHUNKS
    return sorted(p for p in d.glob("*.json") if not p.name.startswith(TMP_PREFIX)) if d.is_dir() else []


#: Message prefix of the rows of a task whose worker was lost (Dask gave up on it): not a result
#: of the point, so a resumed sweep computes the point again.
LOST = "lost worker: "
_LOST_OLD = ("KilledWorker", "CommClosedError", "FutureCancelledError", "CancelledError")


def is_lost(row: dict) -> bool:
    """Whether a stored row records a lost worker rather than the point's own outcome."""
    msg = str(row.get("message") or "")
    return row.get("status") == "error" and (msg.startswith(LOST) or msg.startswith(_LOST_OLD))


def _check_row(r) -> None:
    if not isinstance(r, dict) or not isinstance(r.get("key"), str) or not r["key"]:
        raise ValueError("a row without a key")
    if r.get("status") not in ("ok", "unstable", "error") or not isinstance(r.get("message", ""), (str, type(None))):
        raise ValueError(f"a row with status {r.get('status')!r}")
    for m in METRICS:
        v = r.get(m)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ValueError(f"a row whose {m} is {type(v).__name__}")


def _read_rows(path: Path, parquet: bool) -> list[dict]:
    import json

    if parquet:
        import pyarrow.parquet as pq

        rows = pq.read_table(path).to_pylist()
    else:
        rows = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(rows, list):
            raise ValueError("not a list of rows")
    for r in rows:
        _check_row(r)
    return rows


def stored_rows(out: Path, damaged: list | None = None) -> dict[str, dict]:
    """Rows already stored in ``out`` (the merged table, then the chunk files), by key.

    The first row of a key wins, except that a point's own outcome replaces a :func:`is_lost`
    row. A file that cannot be read as rows (truncated, not JSON or Parquet, rows without a key
    or with the wrong types) raises ``ValueError`` naming it; with ``damaged`` (a list), it is
    skipped instead and ``(path, reason)`` appended, so that its points count as not stored.
    """
    rows: dict[str, dict] = {}
    files = ([(Path(out) / RESULTS, True)] if (Path(out) / RESULTS).exists() else []) + \
        [(f, False) for f in _chunk_files(out)]
    for path, parquet in files:
        try:
            found = _read_rows(path, parquet)
        except Exception as exc:  # noqa: BLE001 - ArrowInvalid, JSONDecodeError, UnicodeDecodeError, OSError...
            why = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
            if damaged is None:
                raise ValueError(f"{path} is damaged ({why})") from None
            damaged.append((path, why))
            continue
        for r in found:
            if r["key"] not in rows or (is_lost(rows[r["key"]]) and not is_lost(r)):
                rows[r["key"]] = r
    return rows


def merge(out: Path, spec, points: list, into: Path | None = None) -> tuple[int, list]:
    """Merge the stored rows of ``points`` into ``results.parquet`` (atomic).

    Rows of keys not in ``points`` (another spec, another package version) are left out. Input
    columns come from the points themselves, metrics from the stored rows. The table is written
    into ``into`` (a stage of :func:`flexarm_mj.model.fileio.staged_output`, moved into ``out`` at
    the sweep's commit; the chunks stay until :func:`remove_chunks` after it), or, without it,
    straight into ``out``, the chunks removed at once.

    Returns
    -------
    (int, list)
        Number of rows written, the points still missing.
    """
    import pyarrow.parquet as pq

    stored = stored_rows(out, damaged=[])     # damaged files: their points were computed again
    rows, missing = [], []
    for p in points:
        if p.key in stored:
            r = stored[p.key]
            rows.append(_row(p, {k: r[k] for k in ("status", "message", *METRICS)}))
        else:
            missing.append(p)
    with atomic_path(Path(into if into is not None else out) / RESULTS) as tmp:
        pq.write_table(_to_table(spec, rows), tmp)
    if into is None:
        remove_chunks(out)
    return len(rows), missing


def remove_chunks(out: Path) -> None:
    """Remove the chunk files (and their folder) once the merged table holds their rows."""
    for f in _chunk_files(out):
        f.unlink(missing_ok=True)
    for f in (Path(out) / CHUNKS).glob(TMP_PREFIX + "*"):  # left by a driver killed mid-write
        f.unlink(missing_ok=True)
    try:
        os.rmdir(Path(out) / CHUNKS)
    except OSError:
        pass


def read_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read ``results.parquet`` (or the folder holding it) as ``{column: ndarray}`` (no pandas needed)."""
    import pyarrow.parquet as pq

    path = Path(path)
    if path.is_dir():
        path = path / RESULTS
    t = pq.read_table(path)
    return {name: np.asarray(t.column(name).to_pylist(),
                             dtype=object if t.schema.field(name).type == "string" else None)
            for name in t.column_names}
