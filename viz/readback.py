"""Read a saved recording back (for tests and checks), with ``rerun.chunk.RrdReader``.

``rerun.dataframe`` is gone in Rerun 0.41; the chunks of the first recording store
are streamed and their Arrow record batches concatenated per entity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

__all__ = ["entity_paths", "read_column", "read_translations", "read_scalars", "recording_problem",
           "recording_content_sha256"]


def _batches(path: Path, entity: str) -> list[pa.RecordBatch]:
    entity = entity if entity.startswith("/") else "/" + entity
    return [chunk.to_record_batch() for chunk in RrdReader(path).store().stream() if chunk.entity_path == entity]


def entity_paths(path: Path) -> dict[str, bool]:
    """Every entity path in the recording -> whether it holds static data."""
    out: dict[str, bool] = {}
    for chunk in RrdReader(path).store().stream():
        out[chunk.entity_path] = out.get(chunk.entity_path, False) or chunk.is_static
    return out


def read_column(path: Path, entity: str, column: str, timeline: str = "sim_time") -> tuple[np.ndarray, list]:
    """Times (s) and values of one component column of an entity, sorted by time.

    Parameters
    ----------
    path : the ``.rrd`` file.
    entity : entity path, e.g. ``"world/wedge"``.
    column : component column, e.g. ``"Transform3D:translation"``.
    timeline : a duration timeline.
    """
    times, values = [], []
    for batch in _batches(path, entity):
        if column not in batch.schema.names or timeline not in batch.schema.names:
            continue
        t = batch.column(timeline).cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9
        col = batch.column(column).to_pylist()
        for ti, v in zip(t, col, strict=True):
            if v is not None:
                times.append(float(ti))
                values.append(v)
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


def read_translations(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """Logged ``Transform3D`` translations of an entity: times (s) and positions (m), shape (n, 3)."""
    t, values = read_column(path, entity, "Transform3D:translation")
    return t, np.array([v[0] for v in values], dtype=float).reshape(-1, 3)


def read_scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """Logged ``Scalars`` of an entity: times (s) and values."""
    t, values = read_column(path, entity, "Scalars:scalars")
    return t, np.array([v[0] for v in values], dtype=float)


def recording_content_sha256(path: Path, timeline: str = "sim_time") -> str:
    """A SHA-256 of what a recording shows: every entity, every component column, every
    value at its time on ``timeline`` (static data at no time), hex.

    Two recordings of the same run give the same digest, while their bytes differ: Rerun
    stamps each recording with a random recording id, each chunk and row with an id made of
    the wall-clock time and a random counter (TUIDs), and its batcher cuts the chunks at
    wall-clock intervals, so the chunk boundaries and their compressed lengths differ too,
    and the recording's properties hold its wall-clock start time. The digest leaves out
    exactly those (the ``RowId`` column, the chunking, ``RecordingInfo:start_time``) and
    keeps the rows in time order per column.
    """
    import hashlib
    import json

    rows: dict[tuple[str, str], list] = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times = (batch.column(timeline).cast(pa.int64()).to_pylist() if timeline in names
                 else [None] * batch.num_rows)
        for name in names:
            if name == timeline or "RowId" in name or name in ("log_time", "log_tick", "RecordingInfo:start_time"):
                continue
            values = batch.column(name).to_pylist()
            rows.setdefault((chunk.entity_path, name), []).extend(
                (t, v) for t, v in zip(times, values, strict=True) if v is not None)
    digest = hashlib.sha256()
    for key in sorted(rows):
        ordered = sorted(rows[key], key=lambda tv: -1 if tv[0] is None else tv[0])  # stable: logging order
        digest.update(json.dumps([key, ordered], default=repr, sort_keys=True).encode())
    return digest.hexdigest()


def recording_problem(path: Path) -> str | None:
    """What is wrong with a saved recording, one phrase, or ``None`` when it is whole.

    A recording written by Rerun 0.41 (every ``.rrd`` ewb-mj writes) ends with a footer,
    a manifest of its chunks, written last. A file without one stopped early: a copy cut
    short, a disk that filled, a writer killed before it finished (whole frames, but not
    the whole run), or an older Rerun's format. The frames are read through to say which.
    """
    import warnings

    import rerun_bindings

    try:
        if rerun_bindings.check_for_rrd_footer(str(path)):
            return None
    except Exception:  # noqa: BLE001 - a damaged footer: read the frames to say what is wrong
        pass
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer/manifest: a legacy format"
            for _ in RrdReader(path).stream():
                pass
    except Exception as exc:  # noqa: BLE001 - the reader's own words name the damage
        reason = " ".join(str(exc).split()).split(": ", 1)[-1]
        return f"truncated or damaged ({reason[:200]})"
    return ("truncated: no footer after its last frame (its writer stopped before the end of the run), or written "
            "by an older Rerun")
