"""One registry rule for methods, terms and shear profiles (polyseg_mol._registry)."""

from __future__ import annotations

import pytest

from polyseg_mol import integrators
from polyseg_mol._registry import Registry
from polyseg_mol.model import PROFILES, TERMS


class _Named:
    def __init__(self, name, module="m", qualname="Q"):
        self.name, self.__module__, self.__qualname__ = name, module, qualname


def test_a_class_defined_again_replaces_itself_another_is_refused_and_lookups_list_the_names():
    reg = Registry("widget", "section.widget")
    first, again, other = _Named("a"), _Named("a"), _Named("a", qualname="Other")
    reg.add(first)
    reg.add(again)  # the same module and qualified name: a module or notebook cell run again
    assert reg["a"] is again and list(reg) == ["a"] and len(reg) == 1 and reg.get("b") is None
    with pytest.raises(ValueError, match=r"^widget 'a' is registered already by m\.Q$"):
        reg.add(other)
    with pytest.raises(ValueError, match=r"^section\.widget: unknown widget 'b'; choose one of a$"):
        reg.lookup("b")
    with pytest.raises(TypeError):
        reg["b"] = other
    assert reg.remove("a") is again and "a" not in reg


def test_a_method_redefined_in_its_notebook_cell_replaces_the_old_one():
    def define():
        class Cell(integrators.Integrator):
            name = "test-notebook-cell"
            description = "a method defined in a cell that is run twice"
            options = (integrators.max_steps(10),)

            def start(self, phi0, t_eval, t_end, steady_tol, run): ...
            def advance(self, t_next, budget): ...
            def state_at(self, t): ...

        return Cell

    first, second = define(), define()
    try:
        assert first is not second and integrators.METHODS["test-notebook-cell"] is second
    finally:
        integrators.unregister("test-notebook-cell")


def test_the_three_kinds_share_the_rule():
    assert all(isinstance(r, Registry) for r in (integrators.METHODS, TERMS, PROFILES))
    assert list(TERMS)[:2] == ["segregation", "diffusion"] and list(PROFILES)[:2] == ["bagnold", "uniform"]
