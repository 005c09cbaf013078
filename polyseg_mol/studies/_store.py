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

from ..io._files import written


class PointStore:
    """A directory of finished points."""

    def __init__(self, directory):
        self.directory = Path(directory)

    def path(self, k: int) -> Path:
        return self.directory / f"point-{k:05d}.nc"

    def save(self, k: int, key: str, record: dict) -> None:
        import netCDF4

        self.directory.mkdir(parents=True, exist_ok=True)
        with written(self.path(k)) as tmp, netCDF4.Dataset(tmp, "w") as nc:
            nc.setncattr("key", key)
            nc.setncattr("status", record["status"])
            nc.setncattr("message", record["message"])
            nc.setncattr("stats", json.dumps(record["stats"]))
            for name, value in record["values"].items():
                value = np.asarray(value, dtype=float)
                dims = tuple(f"{name}_{d}" for d in range(value.ndim))
                for dim, n in zip(dims, value.shape, strict=True):
                    nc.createDimension(dim, n)
                nc.createVariable(name, "f8", dims)[...] = value

    def load(self, k: int, key: str) -> dict | None:
        """The stored record of point ``k`` if it did the work ``key``, else None."""
        import netCDF4

        path = self.path(k)
        if not path.exists():
            return None
        with netCDF4.Dataset(path) as nc:
            if nc.getncattr("key") != key:
                return None
            values = {name: np.array(var[...], dtype=float) for name, var in nc.variables.items()}
            return {"status": nc.getncattr("status"), "message": nc.getncattr("message"),
                    "stats": json.loads(nc.getncattr("stats")), "values": values}
