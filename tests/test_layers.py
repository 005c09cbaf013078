"""The package's import graph: the layer contract of pyproject.toml holds and no module import cycle exists.

The contract itself is checked by ``lint-imports`` (import-linter) in CI; this test runs the same
contract and adds what a layers contract cannot see: cycles between modules of one layer.
"""

from __future__ import annotations

import logging
import pathlib

import grimp
import pytest
from importlinter.cli import EXIT_STATUS_SUCCESS, lint_imports

PACKAGE = "polyseg_mol"


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph(PACKAGE)


def test_layer_contract_is_kept():
    config = pathlib.Path(__file__).parents[1] / "pyproject.toml"  # its [tool.importlinter] contracts
    loggers = [logging.getLogger(name) for name in logging.root.manager.loggerDict]
    enabled = [logger for logger in loggers if not logger.disabled]
    try:
        assert lint_imports(config_filename=str(config), no_cache=True, no_logo=True) == EXIT_STATUS_SUCCESS
    finally:  # import-linter's logging set-up disables every logger that exists: the package's, for later tests
        for logger in enabled:
            logger.disabled = False


def test_only_the_command_line_imports_the_package_root(graph):
    """The root imports every layer, so a layer that imports it would depend on all the others."""
    importers = {m for m in graph.modules if PACKAGE in graph.find_modules_directly_imported_by(m)}
    assert importers <= {f"{PACKAGE}.cli._main"}  # for __version__


def test_no_module_import_cycle(graph):
    cycles = []
    for importer in sorted(graph.modules - {PACKAGE}):
        for imported in sorted(graph.find_modules_directly_imported_by(importer) - {PACKAGE}):
            back = graph.find_shortest_chain(importer=imported, imported=importer)
            if back is not None:
                cycles.append(" -> ".join((importer, *back)))
    assert cycles == []


def test_the_model_never_imports_verification_or_integrators(graph):
    """The verification layer sits above the model it checks (an earlier layout had it below)."""
    for higher in ("exact", "integrators", "linalg", "studies", "cli", "problem"):
        assert not graph.chain_exists(importer=f"{PACKAGE}.model", imported=f"{PACKAGE}.{higher}", as_packages=True)
