"""The on-disk store of a study: one netCDF file per finished point, written as it finishes.

``<store>/point-00012.nc`` holds point 12's status, message, statistics and
quantities, and the JSON key of the work it did (scene, method, settings).
A study started again with ``resume=True`` loads every stored point whose
key matches and recomputes only the others.  Files appear atomically, so an
interrupted study leaves only whole points behind.  A study that starts
afresh first removes every point an earlier one stored there
(:meth:`PointStore.discard`), so the store never mixes two studies' points.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from ..io import DatasetParts, read, save

SUFFIX = ".nc"
#: a stored point's file name, and the temporary file a write that was killed left of one
POINT_NAME = re.compile(r"point-(\d+)" + re.escape(SUFFIX))
TEMPORARY_NAME = re.compile(r"\.point-\d+" + re.escape(SUFFIX) + r"\..+")


class PointStore:
    """A directory of finished points, each a dataset written through :func:`polyseg_mol.io.save`."""

    def __init__(self, directory):
        self.directory = Path(directory)

    def path(self, k: int) -> Path:
        return self.directory / f"point-{k:05d}{SUFFIX}"

    def discard(self, keep: int = 0) -> int:
        """Remove the stored points numbered ``keep`` and above, and temporaries of killed writes.

        ``keep=0`` (a study started afresh) empties the store of points;
        a resumed study of ``n`` points keeps ``0 ... n-1``, whose keys say
        whether they can be reused.  Other files in the directory are left
        alone.  Returns the number of points removed.
        """
        try:
            names = [p.name for p in self.directory.iterdir()]
        except (FileNotFoundError, NotADirectoryError):
            return 0
        removed = 0
        for name in names:
            point = POINT_NAME.fullmatch(name)
            if point and int(point.group(1)) >= keep:
                (self.directory / name).unlink(missing_ok=True)
                removed += 1
            elif TEMPORARY_NAME.fullmatch(name):
                (self.directory / name).unlink(missing_ok=True)
        return removed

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
