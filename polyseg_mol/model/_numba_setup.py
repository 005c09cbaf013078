"""What the numba kernels share and the module that defines them must not import: kernel codes, the disk cache.

A leaf of the kernel modules (:mod:`polyseg_mol.model._numba_primitives`,
:mod:`~polyseg_mol.model._numba_kernels`, :mod:`polyseg_mol.linalg._banded_numba`)
and of their glue (:mod:`polyseg_mol.model._numba`), so that none of them
imports another in a cycle.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
from pathlib import Path

from ._shear import Bagnold, Uniform

#: the package's directory, whose kernel modules :func:`kernels_fingerprint` reads
PACKAGE_ROOT = Path(__file__).resolve().parent.parent

#: limiter name -> kernel code (each must still be the package's own function in the registry)
LIMITER_CODES = {"superbee": 0, "minmod": 1, "vanleer": 2, "mc": 3, "koren": 4, "vanalbada": 5, "upwind": 6}
#: face flux -> kernel code
FLUX_CODES = {"consistent": 0, "paper": 1}
#: shear-profile class -> kernel code: 0, ``gammadot / K = 1``; 1, ``table / sbar``
SHEAR_CODES = {Uniform: 0, Bagnold: 1}


@functools.cache
def installed() -> bool:
    """Whether numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


@functools.cache
def disk_cache() -> bool:
    """Import numba and point its on-disk cache at :func:`polyseg_mol.cache.numba_directory` (once per
    process, before any of the package's kernels is defined); whether kernels are kept on disk.

    A ``NUMBA_CACHE_DIR`` the user has set is left as it is.  A module of
    kernels passes the result as ``cache=`` to ``numba.njit``.
    """
    import numba

    from .. import cache

    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    path = cache.numba_directory()
    if path is None:
        return False
    numba.config.CACHE_DIR = os.path.join(path, kernels_fingerprint(numba.__version__))
    return True


def kernels_fingerprint(version: str, root: Path | None = None) -> str:
    """A digest of every kernel module's source under ``root`` (``*numba*.py``) and numba's version.

    numba checks a cached kernel against the time stamp of its own file only, not of the files
    whose functions it calls: a kernel kept from an earlier version of the package would be
    loaded after an upgrade that changed only a function it calls.  Each set of kernel sources
    gets its own directory, so a cached kernel always matches the sources it was compiled from.
    """
    root = PACKAGE_ROOT if root is None else root
    digest = hashlib.sha256(version.encode())
    for source in sorted(root.rglob("*numba*.py")):
        digest.update(source.relative_to(root).as_posix().encode() + b"\0" + source.read_bytes())
    return digest.hexdigest()[:16]
