"""Integrator classes and scenes survive a pickle round trip (process pools and caches need it),
and every method declares its capabilities as class attributes."""

from __future__ import annotations

import importlib
import pickle

import pytest

import polyseg_mol as pm

SMALL = dict(sizes=[0.5, 1.0], C=1.0, D=0.01, nz=10, t_end=0.5)
# what each method declares; the failure analysis and the loop read these, never the names
NEWTON = {"cvode", "cvode-sparse", "cvode-gmres", "ida", "scipy-bdf", "scipy-radau", "scipy-lsoda",
          "diffrax-kvaerno5", "diffrax-kencarp4"}
COMPILED = {"tvd-jax", "tvd-ssprk2-jax", "tvd-ssprk3-jax", "diffrax-kvaerno5", "diffrax-kencarp4", "diffrax-tsit5"}
EXACT_JACOBIAN = {"cvode-sparse", "ida", "diffrax-kvaerno5", "diffrax-kencarp4"}


def _by_qualname(cls):
    obj = importlib.import_module(cls.__module__)
    for part in cls.__qualname__.split("."):
        obj = getattr(obj, part)
    return obj


@pytest.mark.parametrize("method", list(pm.METHODS))
def test_every_method_class_pickles_to_itself(method):
    cls = pm.METHODS[method]
    assert "<locals>" not in cls.__qualname__
    assert _by_qualname(cls) is cls
    assert pickle.loads(pickle.dumps(cls)) is cls


@pytest.fixture(scope="module")
def small_model():
    return pm.Model.from_scene(pm.Scene(**SMALL))


@pytest.mark.parametrize("method", list(pm.METHODS))
def test_an_instance_class_is_importable_and_pickles(method, small_model):
    stepper = pm.METHODS[method](small_model)  # validates only: no work before integrate
    cls = type(stepper)
    assert _by_qualname(cls) is cls
    assert pickle.loads(pickle.dumps(cls)) is cls is pm.METHODS[method]


def test_capabilities_are_declared():
    tsit5, kvaerno5, sparse = (pm.METHODS[m] for m in ("diffrax-tsit5", "diffrax-kvaerno5", "cvode-sparse"))
    assert tsit5.adaptive and not tsit5.newton and tsit5.compiled
    assert kvaerno5.newton and kvaerno5.compiled and kvaerno5.exact_jacobian
    assert sparse.exact_jacobian and sparse.newton and not sparse.compiled and not sparse.takes_forcing
    assert not pm.METHODS["cvode"].exact_jacobian and pm.METHODS["cvode"].takes_forcing
    for name, cls in pm.METHODS.items():
        assert (cls.newton, cls.compiled, cls.exact_jacobian) == (
            name in NEWTON, name in COMPILED, name in EXACT_JACOBIAN), name
        assert cls.newton <= cls.adaptive  # every Newton method here controls its error
        assert not (cls.compiled and cls.takes_forcing)  # the forcing is evaluated with numpy


def test_the_failure_analysis_reads_newton(small_model):
    from polyseg_mol.integrators._causes import uses_newton

    assert uses_newton(pm.METHODS["diffrax-kvaerno5"](small_model))
    assert not uses_newton(pm.METHODS["diffrax-tsit5"](small_model))

    class NewtonTsit5(pm.METHODS["diffrax-tsit5"]):  # no name: not registered
        newton = True

    assert uses_newton(NewtonTsit5(small_model))


@pytest.mark.parametrize("name", sorted(pm.builtin_scenes()))
def test_builtin_scenes_pickle(name):
    scene = pm.Scene.builtin(name)
    again = pickle.loads(pickle.dumps(scene))
    assert again == scene and hash(again) == hash(scene) and again.to_toml() == scene.to_toml()


def test_a_layered_scene_pickles():
    scene = pm.Scene(sizes=[0.5, 1.0], mixture="layered", C=1.0, D=0.0, t_end=1.0,
                     layers=({"top": 0.5, "fractions": [0.0, 1.0]}, {"top": 1.0, "fractions": [1.0, 0.0]}))
    assert pickle.loads(pickle.dumps(scene)) == scene
