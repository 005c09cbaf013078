"""``python -m polyseg_mol``: the ``polyseg`` command line."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
