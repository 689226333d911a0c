"""Output writers.  Every file that is not a stream is written atomically (temporary file,
then rename), so a killed run never leaves a truncated file that reads as valid."""
from __future__ import annotations

import csv
import io
import json
import os
import tempfile
import threading

import numpy as np
import yaml

from scenes.base import read_csv_table


_umask_lock = threading.Lock()


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back, under a lock)."""
    with _umask_lock:
        m = os.umask(0o022)
        os.umask(m)
    return m


def atomic_write_bytes(path: str, data: bytes):
    """Write `data` to `path` through a temporary file and a rename.  The file gets the mode
    a plain open() would give it (0666 less the umask), not mkstemp's 0600: run folders on a
    shared disk stay readable by the others who may read them."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str, text: str):
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str, obj):
    atomic_write_text(path, json.dumps(obj, indent=2, default=_jsonable) + "\n")


def write_yaml(path: str, obj):
    atomic_write_text(path, yaml.safe_dump(obj, sort_keys=False))


def write_npz(path: str, **arrays):
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _jsonable(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


class CsvStream:
    """A CSV written row by row and flushed, for logs that grow during a run."""

    def __init__(self, path: str, columns: list, append: bool = False):
        self.path, self.columns = path, list(columns)
        exists = append and os.path.exists(path)
        self.f = open(path, "a" if exists else "w", newline="")
        self.w = csv.writer(self.f)
        if not exists:
            self.w.writerow(self.columns)
        self.rows_since_flush = 0

    def write(self, row: dict):
        self.w.writerow([_fmt(row.get(c, "")) for c in self.columns])
        self.rows_since_flush += 1
        if self.rows_since_flush >= 50:
            self.flush()

    def flush(self):
        self.f.flush()
        self.rows_since_flush = 0

    def close(self):
        self.f.close()


def _fmt(v):
    if isinstance(v, float):
        return repr(v) if np.isfinite(v) else "nan"
    return v


def read_csv(path: str) -> dict:
    """A CSV with a header as {column: numpy array}."""
    return read_csv_table(path)


def snapshot_arrays(state: dict, t: float) -> dict:
    """The snapshot contract: t, x, y, u, v, p, rho, kind (0 fluid, 1 wall, 2 dummy),
    free_surface, alive."""
    return dict(t=np.float64(t), x=state["x"][:, 0], y=state["x"][:, 1],
                u=state["v"][:, 0], v=state["v"][:, 1], p=state["p"], rho=state["rho"],
                kind=state["kind"].astype(np.int8), free_surface=state["free_surface"].astype(np.int8),
                alive=state["alive"].astype(np.int8))
