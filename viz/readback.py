"""Read a saved recording back (for tests and checks), with ``rerun.chunk.RrdReader``.

``rerun.dataframe`` is gone in Rerun 0.41; the chunks of the first recording store
are streamed and their Arrow record batches concatenated per entity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

__all__ = ["entity_paths", "read_column", "read_translations", "read_scalars", "recording_problem"]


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
