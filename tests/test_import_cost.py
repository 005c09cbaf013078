"""What ``import polyseg_mol`` loads, and that every public name is still there.

The package and its subpackages import their public names on first use
(PEP 562 ``__getattr__``); these tests pin the modules a bare import loads,
so that an eager import creeping back is noticed, and check that each name
of every ``__all__`` resolves, by attribute and by ``from ... import``.
Times are not asserted (``comparisons/bench_startup.py`` measures them).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

#: third-party libraries that a bare import must not load (numpy included: nothing needs it yet)
HEAVY = ("numpy", "scipy", "pandas", "xarray", "jax", "sksundae", "numba", "matplotlib", "dask", "netCDF4",
         "diffrax", "tqdm")
SUBPACKAGES = ("polyseg_mol", "polyseg_mol.integrators", "polyseg_mol.studies", "polyseg_mol.exact",
               "polyseg_mol.io", "polyseg_mol.model", "polyseg_mol.problem", "polyseg_mol.cli")


def _loaded_after(code: str) -> dict:
    """The polyseg_mol modules and the :data:`HEAVY` libraries loaded after ``code``, in a fresh process."""
    probe = (f"import sys, json\n{code}\n"
             "print(json.dumps({'ours': sorted(m for m in sys.modules if m.split('.')[0] == 'polyseg_mol'),"
             f" 'heavy': sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r}),"
             " 'out': globals().get('out')}))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_bare_import_loads_only_the_package_face():
    loaded = _loaded_after("import polyseg_mol")
    assert loaded["ours"] == ["polyseg_mol", "polyseg_mol._lazy"]
    assert loaded["heavy"] == []


def test_a_scene_loads_no_integrator_and_a_solve_no_heavy_library():
    scene = _loaded_after("import polyseg_mol as pm\npm.Scene.builtin('paper-fig2')")
    assert not [m for m in scene["ours"] if m.startswith(("polyseg_mol.integrators", "polyseg_mol.studies",
                                                          "polyseg_mol.exact", "polyseg_mol.linalg"))]
    assert scene["heavy"] == ["numpy"]
    solved = _loaded_after("import polyseg_mol as pm\n"
                           "pm.solve(pm.Scene.builtin('paper-fig2').replace(nz=8, ns=3, t_end=0.05), 'tvd')")
    assert "polyseg_mol.integrators._tvd" in solved["ours"]
    assert not [m for m in solved["ours"] if m.startswith(("polyseg_mol.studies", "polyseg_mol.exact"))]
    assert set(solved["heavy"]) - {"numba"} == {"numpy"}  # numba: where backend="auto" picks a compiled kernel


@pytest.mark.parametrize("package", SUBPACKAGES)
def test_every_public_name_resolves(package):
    module = importlib.import_module(package)
    names = [*module.__all__, *(["plotting"] if package == "polyseg_mol" else [])]
    assert set(names) <= set(dir(module))
    for name in names:
        assert getattr(module, name) is not None
        assert name in vars(module)  # resolved once, then a plain attribute
    with pytest.raises(AttributeError, match=f"module '{package}' has no attribute 'no_such_name'"):
        module.no_such_name  # noqa: B018


def test_from_import_of_every_name_in_a_fresh_process():
    code = ("import polyseg_mol as pm\nnames = list(pm.__all__)\n"
            "for name in names:\n    exec(f'from polyseg_mol import {name}')\n"
            "out = sorted(n for n in names if getattr(pm, n) is not globals()[n])")
    loaded = _loaded_after(code)
    assert loaded["out"] == []
    assert "matplotlib" not in loaded["heavy"]  # plotting is not in __all__: only asked for by name


def test_methods_lists_every_shipped_method_in_order_whichever_module_came_first():
    import polyseg_mol as pm
    from polyseg_mol.integrators import Integrator, _base

    expected = []
    for module in _base.SHIPPED:
        defined = vars(importlib.import_module(module, "polyseg_mol.integrators")).values()
        expected += [c.name for c in defined if isinstance(c, type) and issubclass(c, Integrator)
                     and "name" in c.__dict__ and c.__module__ == "polyseg_mol.integrators" + module]
    assert list(pm.METHODS)[:len(expected)] == expected
    assert {"tvd", "cvode-gmres", "ida", "scipy-bdf", "diffrax-tsit5"} <= set(expected)
    fresh = _loaded_after("import polyseg_mol as pm\nout = list(pm.METHODS)")["out"]
    entered = _loaded_after("import polyseg_mol.integrators.diffrax._integrator\n"
                            "import polyseg_mol.integrators.sundials._ida\n"
                            "from polyseg_mol.integrators import get_integrator\n"
                            "get_integrator('tvd')\n"
                            "from polyseg_mol.integrators._base import METHODS\nout = list(METHODS)")["out"]
    assert fresh == entered == expected


def test_threads_asking_for_a_method_first_all_find_it():
    """The first read of METHODS imports the shipped modules once; other threads wait for it, none sees it half-full."""
    code = ("import threading\nfrom polyseg_mol.integrators import get_integrator\n"
            "barrier, out = threading.Barrier(8), []\n"
            "def ask():\n    barrier.wait()\n    out.append(get_integrator('diffrax-tsit5').name)\n"
            "threads = [threading.Thread(target=ask) for _ in range(8)]\n"
            "for t in threads: t.start()\nfor t in threads: t.join()")
    assert _loaded_after(code)["out"] == ["diffrax-tsit5"] * 8
