"""``python -m polyseg_mol``: the ``polyseg`` command line."""

from .cli._main import main

if __name__ == "__main__":
    raise SystemExit(main())
