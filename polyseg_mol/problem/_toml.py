"""Reading a scene file: UTF-8 TOML, a leading byte-order mark skipped, every failure a SceneError naming the file."""

from __future__ import annotations

import codecs
import tomllib
from pathlib import Path

from ..errors import SceneError


def read_toml(path) -> dict:
    """The TOML table in the file ``path``.

    TOML files are UTF-8 (TOML 1.0); editors on Windows often start them with a byte-order mark,
    which is skipped.  A file that cannot be read, is not UTF-8, or is not TOML raises a
    :class:`~polyseg_mol.SceneError` naming the file (and, for bad bytes, their byte offset).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        reason = "does not exist" if isinstance(exc, FileNotFoundError) else f"cannot be read ({exc.strerror})"
        raise SceneError(f"scene file {str(path)!r} {reason}") from None
    start = len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0
    try:
        text = raw[start:].decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = raw[start + exc.start:start + exc.end]
        raise SceneError(f"scene file {str(path)!r} is not UTF-8 text: byte {bad.hex(' ')} at byte offset "
                         f"{start + exc.start} ({exc.reason}); save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene file {str(path)!r} is not valid TOML: {exc}") from None
