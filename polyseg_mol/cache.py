"""The persistent cache of compiled programs: JAX's compilation cache, on disk.

A method that compiles with JAX (``tvd-jax``, ``cvode-sparse``, ``ida``,
the ``diffrax-*`` methods, and ``cvode``/``cvode-gmres``/``scipy-*`` with
``backend="jax"``) stores each compiled XLA executable here, so that a later
process with the same program (same shapes, options and package versions)
loads it instead of compiling again.  Tracing a program is not cached: a
diffrax program, whose cost is mostly tracing, gains little.

Where it lives, first match wins:

1. :func:`configure` called in this process;
2. the environment variable ``POLYSEG_CACHE_DIR``: a directory, or ``off``
   (also ``0``, ``false``, ``none`` or empty) to turn the cache off;
3. ``jax`` in the user cache directory of the platform,
   ``platformdirs.user_cache_dir("polyseg_mol")``: on Linux
   ``$XDG_CACHE_HOME/polyseg_mol/jax``, else ``~/.cache/polyseg_mol/jax``; on
   macOS ``~/Library/Caches/polyseg_mol/jax``; on Windows under
   ``%LOCALAPPDATA%``.

A directory given to :func:`configure` (or ``--cache-dir``) that cannot be
created or written is a ``ValueError`` at once.  One that comes from the
environment or the default is a warning, once, when JAX is first set up,
and the cache is off: the setting outlives the command that meets it, and
compiling without a cache still gives the same numbers.

The kernels of the ``numba`` backend are kept by numba itself, in
:func:`numba_directory` (``numba`` inside a configured directory, beside
``jax`` by default; off when this cache is off), unless ``NUMBA_CACHE_DIR``
is set; :func:`info` and :func:`clear` count and remove JAX's entries and
those kernels (in the package's directory only, never a ``NUMBA_CACHE_DIR``
of the user's).

The command line: ``polyseg cache info`` and ``polyseg cache clear``, and
``polyseg run --cache-dir DIR`` / ``--no-cache``.

Only share a cache directory with users you trust: JAX runs what it loads
from there.
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass

__all__ = ["CacheInfo", "clear", "configure", "directory", "info", "numba_directory"]

ENV = "POLYSEG_CACHE_DIR"
OFF_VALUES = ("", "off", "0", "false", "none")
#: suffixes of the files JAX's cache writes (an entry and its access time)
ENTRY_SUFFIXES = ("-cache", "-atime")
#: numba's files of a cached kernel: its index (one per kernel), then its compiled code
KERNEL_SUFFIXES = (".nbi", ".nbc")
#: the standard cache-directory tag (https://bford.info/cachedir/), written on first use
TAG_NAME = "CACHEDIR.TAG"
TAG_TEXT = ("Signature: 8a477f597d28d172789f06886806bc55\n"
            "# This directory holds compiled programs of polyseg_mol (JAX's persistent compilation cache).\n")

_configured: list = []  # [path or None] once configure() was called
_warned: set = set()  # unusable directories already warned about in this process
log = logging.getLogger(__name__)  # where the cache points when JAX is set up (INFO), an unusable one (WARNING)


def _default() -> str:
    import platformdirs  # here, not when the package is imported: asked once JAX is set up

    return os.path.join(platformdirs.user_cache_dir("polyseg_mol"), "jax")


def directory() -> str | None:
    """The cache directory in force, or None when the cache is off."""
    if _configured:
        return _configured[0]
    value = os.environ.get(ENV)
    if value is None:
        return _default()
    if value.strip().lower() in OFF_VALUES:
        return None
    return os.path.abspath(os.path.expanduser(value))


def numba_directory() -> str | None:
    """Where numba keeps the package's compiled kernels on disk, or None when they are not kept.

    ``numba`` inside the :func:`directory` given to :func:`configure` or by
    ``POLYSEG_CACHE_DIR``, and beside the default ``jax`` directory otherwise
    (``platformdirs.user_cache_dir("polyseg_mol")/numba``).  None when the
    cache is off, and when that directory cannot be created or written (a
    warning on the log, once): the kernels are then compiled in every
    process.  numba reads it once, when the package's kernels are first
    loaded; a ``NUMBA_CACHE_DIR`` of the user's own takes precedence
    (:mod:`polyseg_mol.model._numba`).
    """
    path = _numba_path()
    if path is None:
        return None
    reason = _unusable(path)
    if reason:
        if path not in _warned:
            _warned.add(path)
            log.warning("cache directory %r cannot be used: %s; numba's kernels are not cached", path, reason)
        return None
    return path


def _numba_path() -> str | None:
    """:func:`numba_directory`'s path, not created or probed."""
    path = directory()
    if path is None:
        return None
    return os.path.join(path if (_configured or ENV in os.environ) else os.path.dirname(path), "numba")


def configure(path) -> None:
    """Use ``path`` as the cache directory from now on; ``None`` turns the cache off.

    Takes effect for programs compiled after the call, in this process only
    (it overrides ``POLYSEG_CACHE_DIR``).  The directory is created (with
    its ``CACHEDIR.TAG``) and checked to take new files at once, so that a
    cache that cannot work is an error here rather than no cache later.

    Raises
    ------
    ValueError
        If ``path`` is neither a directory name nor None, or the directory
        cannot be created or written (the message names it and the reason).
    """
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path: must be a directory name or None, got {path!r}")
    path = None if path is None else os.path.abspath(os.fspath(path))
    if path is not None:
        reason = _unusable(path)
        if reason:
            raise ValueError(f"cache directory {path!r} cannot be used: {reason}")
    _configured[:] = [path]
    if "jax" in sys.modules:  # already set up by _jax.jax_modules: apply now
        apply()


def _unusable(path: str) -> str | None:
    """Why ``path`` cannot hold the cache (it is created and tagged first), or None when it can."""
    if os.path.exists(path) and not os.path.isdir(path):
        return "it exists and is not a directory"
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        return f"cannot create it ({exc.strerror or exc})"
    try:
        tag = os.path.join(path, TAG_NAME)
        if not os.path.exists(tag):
            with open(tag, "w") as fh:
                fh.write(TAG_TEXT)
        with tempfile.TemporaryFile(dir=path):  # an existing tag says nothing of writing now
            pass
    except OSError as exc:
        return f"cannot write in it ({exc.strerror or exc})"
    return None


def apply() -> None:
    """Point JAX's persistent compilation cache at :func:`directory` (called once JAX is imported).

    A directory from ``POLYSEG_CACHE_DIR`` or the default that cannot be
    created or written turns the cache off with one warning naming it and
    the reason: compiling still works, and a setting of the environment
    should not stop every run of every program that imports the package.
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    path = directory()
    if path is not None:
        reason = _unusable(path)
        if reason:
            if path not in _warned:
                _warned.add(path)
                source = "configured" if _configured else ENV if ENV in os.environ else "the default"
                warnings.warn(f"cache directory {path!r} ({source}) cannot be used: {reason}; compiled programs "
                              f"are not cached (set {ENV} to a writable directory, or to 'off')", stacklevel=2)
                log.warning("cache directory %r (%s) cannot be used: %s; the persistent cache is off",
                            path, source, reason)
            path = None
    log.info("persistent cache of compiled programs: %s", path if path is not None else "off")
    compilation_cache.reset_cache()
    jax.config.update("jax_enable_compilation_cache", path is not None)
    jax.config.update("jax_compilation_cache_dir", path)
    # cache every program: most of ours compile in well under JAX's default 1 s threshold
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


@dataclass(frozen=True)
class CacheInfo:
    """What :func:`info` reports."""

    directory: str | None
    entries: int
    size_bytes: int
    #: numba's directory of the package's compiled kernels, their number and size on disk
    kernel_directory: str | None = None
    kernels: int = 0
    kernel_bytes: int = 0

    def __str__(self) -> str:
        if self.directory is None:
            return "cache            off"
        return (f"cache            {self.directory}\n"
                f"entries          {self.entries}\n"
                f"size             {self.size_bytes / 2**20:.1f} MiB\n"
                f"numba kernels    {self.kernels} ({self.kernel_bytes / 2**20:.1f} MiB) in {self.kernel_directory}")


def _entries(path):
    try:
        names = os.listdir(path)
    except (FileNotFoundError, NotADirectoryError):
        return []
    return [os.path.join(path, n) for n in names if n.endswith(ENTRY_SUFFIXES)]


def _kernel_files(path) -> list[str]:
    """numba's index (``.nbi``) and compiled (``.nbc``) files anywhere under ``path``."""
    if path is None:
        return []
    return [os.path.join(root, n) for root, _, names in os.walk(path) for n in names
            if n.endswith(KERNEL_SUFFIXES)]


def info() -> CacheInfo:
    """The cache directory, its number of compiled programs and their size on disk, and the same of
    numba's kernels (one index file per kernel)."""
    path = directory()
    if path is None:
        return CacheInfo(None, 0, 0)
    files = _entries(path)
    size = sum(os.path.getsize(f) for f in files if os.path.isfile(f))
    kernel_path = _numba_path()
    kernels = _kernel_files(kernel_path)
    return CacheInfo(path, sum(f.endswith(ENTRY_SUFFIXES[0]) for f in files), size, kernel_path,
                     sum(f.endswith(KERNEL_SUFFIXES[0]) for f in kernels),
                     sum(os.path.getsize(f) for f in kernels if os.path.isfile(f)))


def clear() -> int:
    """Delete the compiled programs in the cache directory and numba's kernels; return how many.

    Only files named like JAX's cache entries and numba's index and compiled
    files are removed, so pointing the cache at a directory that holds other
    files never deletes those.
    """
    path = directory()
    if path is None:
        return 0
    removed = 0
    for f, counted in [(f, ENTRY_SUFFIXES[0]) for f in _entries(path)] + \
            [(f, KERNEL_SUFFIXES[0]) for f in _kernel_files(_numba_path())]:
        try:
            os.remove(f)
        except FileNotFoundError:
            continue
        removed += f.endswith(counted)
    return removed
