"""The on-disk store of a study: one netCDF file per finished point, written as it finishes.

``<store>/point-00012.nc`` holds point 12's status, message, statistics and
quantities, and the JSON key of the work it did (scene, method, settings).
A study started again with ``resume=True`` loads every stored point whose
key matches and recomputes only the others.  Files appear atomically, so an
interrupted study leaves only whole points behind.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io import DatasetParts, read, save

SUFFIX = ".nc"


class PointStore:
    """A directory of finished points, each a dataset written through :func:`polyseg_mol.io.save`."""

    def __init__(self, directory):
        self.directory = Path(directory)

    def path(self, k: int) -> Path:
        return self.directory / f"point-{k:05d}{SUFFIX}"

    def save(self, k: int, key: str, record: dict) -> None:
        data = {}
        for name, value in record["values"].items():
            value = np.asarray(value, dtype=float)
            data[name] = (tuple(f"{name}_{d}" for d in range(value.ndim)), value, {})
        attrs = {"key": key, "status": record["status"], "message": record["message"],
                 "stats": json.dumps(record["stats"])}
        self.directory.mkdir(parents=True, exist_ok=True)
        save(self.path(k), DatasetParts(data=data, attrs=attrs))

    def load(self, k: int, key: str) -> dict | None:
        """The stored record of point ``k`` if it did the work ``key``, else None."""
        path = self.path(k)
        if not path.exists():
            return None
        parts = read(path)
        if parts.attrs.get("key") != key:
            return None
        values = {name: np.array(values, dtype=float) for name, (_, values, _) in parts.data.items()}
        return {"status": str(parts.attrs["status"]), "message": str(parts.attrs["message"]),
                "stats": json.loads(parts.attrs["stats"]), "values": values}
