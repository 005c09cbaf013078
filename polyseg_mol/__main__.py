"""``python -m polyseg_mol`` and the ``polyseg`` console script: the command line as a process."""

from .cli._main import main
from .cli._signals import exit_status


def console() -> int:
    """Run the ``polyseg`` command line as the whole process and return its exit status.

    Unlike ``polyseg_mol.cli.main``, which programs and tests call in-process, this may end the
    process itself (``os._exit``) after an interrupt that left the solve thread inside a compiled
    program, where a normal interpreter exit would abort; see ``polyseg_mol.cli._signals``.
    """
    return exit_status(main())


if __name__ == "__main__":
    raise SystemExit(console())
