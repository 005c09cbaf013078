"""The package's shape: small modules, and spatial operators that do not know their callers."""

from __future__ import annotations

from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "polyseg_mol"
MODULES = sorted(PACKAGE.rglob("*.py"))
MAX_LINES = 400


def test_modules_are_found():
    assert len(MODULES) > 20


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_module_is_small(path):
    n = len(path.read_text().splitlines())
    assert n <= MAX_LINES, f"{path.name} has {n} lines"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_backend_branches_or_caller_switches(path):
    text = path.read_text()
    assert 'startswith("jax")' not in text and "freeze=" not in text
