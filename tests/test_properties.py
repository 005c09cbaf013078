"""Property-based tests (hypothesis): the package's error contract on random input.

* A random *valid* scene (any size classes, mixture kind, physics, limiter, flux and output
  times within the schema) either solves, giving a finite result on the requested grid and
  times that keeps each class's volume, or fails with :class:`polyseg_mol.SolverError`.
* A random *invalid* scene (one field made wrong, an unknown key, a bad table) raises a
  ``ValueError`` (:class:`polyseg_mol.SceneError` is one) whose message names the field, through
  each way of building a scene (``Scene.from_dict``, ``Scene.override``, ``Scene(...)``).
* A random invalid value of a ``solve`` argument or method option raises a ``ValueError``
  naming it, before any work.

No other exception type may escape.  The examples are derandomised (the ``polyseg`` profile in
``conftest.py``) so that every run, on CI too, draws the same ones; the default suite draws a few
hundred, the ``slow`` copies (``-m slow``) ten times as many.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import polyseg_mol as pm

# examples per property in the default suite; the slow copies draw SLOW_FACTOR times as many
VALID_TVD, VALID_ADAPTIVE, INVALID_SCENES, INVALID_OPTIONS = 120, 20, 110, 80
SLOW_FACTOR = 10

NAN, INF = math.nan, math.inf
MANUFACTURED = tuple(sorted(pm.exact.SOLUTIONS))
LIMITERS = tuple(sorted(pm.LIMITERS))
MIXTURES = ("uniform", "fractions", "layered", "array")


def _budget(n):
    return settings(max_examples=n, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# -- valid scenes -------------------------------------------------------------------------------

def _weights(n, positive=False):
    """``n`` non-negative weights, not all zero (all positive with ``positive``)."""
    return st.lists(st.integers(1 if positive else 0, 5), min_size=n, max_size=n).filter(lambda w: sum(w) > 0)


def _fractions(draw, n, normalise):
    w = draw(_weights(n))
    total = sum(w)
    return [x / total for x in w] if not normalise or draw(st.booleans()) else [float(x) for x in w]


@st.composite
def size_fields(draw):
    """``(fields, class sizes, class widths)``: continuous bins or discrete sizes, 1 to 4 classes."""
    if draw(st.booleans()):
        s_min = draw(st.floats(0.05, 0.9))
        s_max = draw(st.floats(s_min + 0.05, 1.0))
        ns = draw(st.integers(1, 4))
        classes = pm.SizeClasses.bins(s_min, s_max, ns)
        return {"s_min": s_min, "s_max": s_max, "ns": ns}, classes.s, classes.w
    sizes = sorted(draw(st.lists(st.floats(0.05, 1.0), min_size=1, max_size=4, unique=True)))
    classes = pm.SizeClasses.values(sizes)
    return {"sizes": sizes}, classes.s, classes.w


@st.composite
def mixture_fields(draw, nz, s, w):
    """The ``[mixture]`` fields of a valid scene: every kind, given explicitly or inferred."""
    ns = len(s)
    kind = draw(st.sampled_from(MIXTURES))
    normalise = draw(st.booleans())
    out = {"normalise": normalise} if normalise or draw(st.booleans()) else {}
    if kind == "uniform":
        field = {}
    elif kind == "fractions":
        field = {"fractions": _fractions(draw, ns, normalise)}
    elif kind == "layered":
        n = draw(st.integers(1, 3))
        tops = sorted(draw(st.lists(st.floats(0.01, 0.99), min_size=n - 1, max_size=n - 1, unique=True))) + [1.0]
        layers = []
        for top in tops:
            if draw(st.booleans()):
                layers.append({"top": top, "fractions": _fractions(draw, ns, normalise)})
            else:  # an s_range holding at least the class j
                j = draw(st.integers(0, ns - 1))
                layers.append({"top": top, "s_range": [draw(st.floats(0.0, s[j])), draw(st.floats(s[j], 1.0))]})
        field = {"layers": layers}
    else:
        rows = [draw(_weights(ns, positive=draw(st.booleans()))) for _ in range(nz)]
        if normalise:  # any positive amounts: rescaled to the partition of unity
            phi = [[float(x) for x in row] for row in rows]
        else:  # a density in s: phi_j w_j sums to 1
            phi = [[x / sum(row) / wj for x, wj in zip(row, w, strict=True)] for row in rows]
        field = {"phi": phi}
    if draw(st.booleans()):  # else the kind follows the one composition field given (uniform: none)
        out["mixture"] = kind
    return {**out, **field}


@st.composite
def scene_fields(draw, manufactured=True):
    """Keyword arguments of a valid ``Scene``: small grids, short runs, every option of the schema.

    ``manufactured=False`` leaves out manufactured solutions, whose sources are compiled with JAX
    per grid and sizes (too slow to solve many of in the default suite).
    """
    nz = draw(st.integers(3, 16))
    sizes, s, w = draw(size_fields())
    fields = {"nz": nz, **sizes}
    if manufactured and draw(st.integers(0, 9)) == 0:
        fields["manufactured"] = draw(st.sampled_from(MANUFACTURED))
    else:
        fields.update(draw(mixture_fields(nz, s, w)))
    fields["C"] = draw(st.one_of(st.just(0.0), st.floats(0.0, 2.0)))
    fields["D"] = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.05)))
    if draw(st.booleans()):
        fields["density"] = draw(st.lists(st.floats(0.5, 2.0), min_size=len(s), max_size=len(s)))
    if draw(st.integers(0, 3)) == 0:
        theta = draw(st.floats(20.0, 40.0))
        fields.update(theta=theta, mu_c=draw(st.floats(0.0, 0.9 * math.tan(math.radians(theta)))),
                      k=draw(st.floats(0.1, 5.0)))
    fields["shear"] = draw(st.sampled_from(("bagnold", "uniform")))
    fields["limiter"] = draw(st.sampled_from(LIMITERS))
    fields["flux"] = draw(st.sampled_from(("consistent", "paper")))
    t_end = draw(st.floats(0.01, 1.0))
    fields["t_end"] = t_end
    if draw(st.booleans()):
        fields["outputs"] = sorted(draw(st.lists(st.floats(0.0, t_end), min_size=1, max_size=4, unique=True)))
    return fields


@st.composite
def solve_arguments(draw, scene, methods):
    """``(method, keyword arguments of solve)``: valid, sometimes too few steps allowed to finish."""
    method = draw(st.sampled_from(methods))
    kw = {}
    if method == "tvd":
        if draw(st.booleans()):
            kw["cfl"] = draw(st.floats(0.05, 1.0))
    else:
        kw["rtol"] = draw(st.sampled_from((1e-3, 1e-4)))
        kw["atol"] = draw(st.sampled_from((1e-6, 1e-8)))
    if draw(st.integers(0, 4)) == 0:  # the failure path: a SolverError is the only way out
        kw["max_steps"] = draw(st.integers(1, 5))
    if draw(st.integers(0, 3)) == 0 and scene.manufactured is None:
        kw["steady_tol"] = draw(st.floats(1e-6, 1.0))
    elif draw(st.booleans()):
        kw["t_eval"] = sorted(draw(st.lists(st.floats(0.0, scene.t_end), min_size=1, max_size=3, unique=True)))
    return method, kw


def _solve_or_solver_error(scene, method, kw):
    """Solve; a SolverError is an allowed outcome, any other exception fails the property.

    A run warns at most once (e.g. a steady state not reached by ``t_end``), never a flood of
    numerical warnings from inside the back end.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            r = pm.solve(scene, method, **kw)
        except pm.SolverError as exc:
            r, failure = None, exc
    assert len(caught) <= 1, [str(w.message) for w in caught[:3]]
    if r is None:
        assert failure.method == method and str(failure)
        return
    requested = np.asarray(kw.get("t_eval", scene.output_times), dtype=float)
    assert r.phi.shape == (len(r.t), scene.nz, scene.n_sizes)
    assert np.all(np.isfinite(r.phi))
    if "steady_tol" in kw:  # stops at the steady state: the outputs up to it
        assert len(r.t) >= 1 and np.all(np.diff(r.t) > 0) and r.t[-1] <= scene.t_end
    else:
        np.testing.assert_array_equal(r.t, requested)
    # the bounds of docs/integrators.md ("Invariants"): finite volumes with zero-flux walls keep each
    # class's volume, and the consistent flux the partition of unity, to round-off in the explicit
    # TVD steps and to about rtol in the methods whose Newton matrix is approximate (the docs' "<= rtol"
    # is measured at the default rtol; at rtol 1e-3 cvode's partition error reaches 1.4 rtol on a
    # four-size layered scene with a density contrast, hence the factor 10)
    bound = 1e-11 if method == "tvd" else 10 * kw["rtol"]
    inv = r.invariants
    if method == "tvd":  # within its stable step the TVD scheme makes no negative phi
        assert inv["min_phi"] >= 0.0, (kw, inv)
    if scene.manufactured is None:
        assert inv["mass_error"] <= bound, (method, kw, inv)
        if scene.flux == "consistent":
            assert inv["partition_error"] <= bound, (method, kw, inv)


@given(fields=scene_fields(manufactured=False), data=st.data())
@_budget(VALID_TVD)
def test_valid_scene_solves_tvd_or_raises_solver_error(fields, data):
    scene = pm.Scene(**fields)
    _solve_or_solver_error(scene, *data.draw(solve_arguments(scene, ("tvd",))))


@given(fields=scene_fields(manufactured=False), data=st.data())
@_budget(VALID_ADAPTIVE)
def test_valid_scene_solves_adaptive_or_raises_solver_error(fields, data):
    scene = pm.Scene(**fields)
    _solve_or_solver_error(scene, *data.draw(solve_arguments(scene, ("cvode", "scipy-bdf"))))


@pytest.mark.slow
@given(fields=scene_fields(), data=st.data())
@_budget(SLOW_FACTOR * (VALID_TVD + VALID_ADAPTIVE))
def test_valid_scene_solves_or_raises_solver_error_long(fields, data):
    scene = pm.Scene(**fields)
    _solve_or_solver_error(scene, *data.draw(solve_arguments(scene, ("tvd", "tvd", "cvode", "scipy-bdf"))))


# -- invalid scenes -----------------------------------------------------------------------------

NON_NUMBERS = st.sampled_from(["1", b"1", True, False, [1.0], {"a": 1.0}, 1 + 1j])
NON_FINITE = st.sampled_from([NAN, INF, -INF, np.float64(NAN)])
NEGATIVE = st.floats(max_value=-1e-9, allow_nan=False, allow_infinity=False)


def _not_one_of(allowed, none=True):
    """Values a name field refuses: any text but the allowed names, numbers, a list, None."""
    bad = st.one_of(st.text(max_size=10), st.integers(), st.just(["superbee"]), *([st.none()] if none else []))
    return bad.filter(lambda v: not (isinstance(v, str) and v in allowed))


def _bad_number(*, positive=False, nonneg=True, none=True):
    """Values a number field refuses: not numbers, not finite, below its range (None: unset)."""
    bad = [NON_NUMBERS, NON_FINITE]
    if nonneg or positive:
        bad.append(NEGATIVE)
    if positive:
        bad.append(st.just(0.0))
    if none:
        bad.append(st.none())
    return st.one_of(*bad)


def _bad_list(n, element):
    """Per-class lists a field refuses: a wrong length, one bad element, or not a list."""
    return st.one_of(
        st.lists(st.floats(0.1, 1.0), max_size=6).filter(lambda v: len(v) != n),
        st.tuples(st.integers(0, n - 1), element).map(lambda e: [e[1] if i == e[0] else 1.0 / n for i in range(n)]),
        st.sampled_from(["0.5", 0.5, {"a": 1.0}]),
    )


@st.composite
def bad_layers(draw, ns):
    """A ``mixture.layers`` value wrong in one way (normalisation off)."""
    ok = {"top": 1.0, "fractions": [1.0 / ns] * ns}
    return draw(st.sampled_from([
        [], "layers", 5, ok, [5], [[1.0]],
        [{**ok, "top": 0.5}],                                                     # the last top is not 1
        [{"top": 0.6, "s_range": [0.0, 1.0]}, {"top": 0.4, "s_range": [0.0, 1.0]}, ok],  # tops decrease
        [{**ok, "top": 0.5}, {**ok, "top": 0.5}, ok],                             # a repeated top
        [{**ok, "top": draw(st.sampled_from([0.0, -0.5, NAN, INF, "1", None]))}, ok],
        [{"top": 1.0}],                                                           # no composition
        [{**ok, "s_range": [0.0, 1.0]}],                                          # two compositions
        [{**ok, "colour": "red"}],                                                # an unknown key
        [{"top": 1.0, "s_range": [1.0, 0.0]}],                                    # reversed
        [{"top": 1.0, "s_range": [0.0, 0.5, 1.0]}],                               # three ends
        [{"top": 1.0, "s_range": [1.5, 2.0]}],                                    # holds no class
        [{"top": 1.0, "s_range": [0.0, NAN]}],
        [{"top": 1.0, "s_range": "all"}],
        [{"top": 1.0, "fractions": [1.0 / ns] * (ns + 1)}],                       # one more than the classes
        [{"top": 1.0, "fractions": [0.0] * ns}],                                  # no material
        [{"top": 1.0, "fractions": [-1.0] + [2.0 / max(ns - 1, 1)] * (ns - 1)}],  # negative
        [{"top": 1.0, "fractions": [0.6] * ns}],                                  # sums to 0.6 ns
    ]))


@st.composite
def bad_phi(draw, nz, ns):
    """A ``mixture.phi`` value wrong in one way (normalisation off)."""
    return draw(st.sampled_from([
        [[1.0] * ns] * (nz + 1), [[1.0] * (ns + 1)] * nz, 5.0, "phi", [[1.0] * ns] * (nz - 1) + [[1.0] * (ns + 1)],
        [[NAN] * ns] * nz, [[INF] * ns] * nz, [[-1.0] * ns] * nz, [[0.0] * ns] * nz, [[{"a": 1}] * ns] * nz,
        [[1 + 1j] * ns] * nz, [[3.0] * ns] * nz,
    ]))


#: the composition fields, each with the mixture kind that reads it
COMPOSITION = {"mixture.fractions": "fractions", "mixture.layers": "layered", "mixture.phi": "array"}
ALL = ("dict", "override", "kwargs")
TABLE = ("dict", "kwargs")  # a value judged beside the scene's other fields


@st.composite
def corruption(draw, scene):
    """``(dotted key, bad value, names one of which the message must hold, routes)``.

    A route is how the value reaches the scene: ``dict`` (``Scene.from_dict`` of the scene's
    table with the key set; the value ``DELETE`` removes it), ``kwargs`` (``Scene(**fields)``
    with the field set) or ``override`` (``scene.override({key: value})``).  A value wrong only
    beside the scene's other fields does not take ``override``, which keeps the other fields
    consistent.  A composition
    field replaces the whole ``[mixture]`` table (normalisation off), so the value alone is judged.
    """
    nz, ns, t = scene.nz, scene.n_sizes, scene.t_end
    bins = scene.sizes is None
    rheology = scene.theta is not None
    choice = draw(st.integers(0, 27))
    if choice == 0:
        value = draw(st.one_of(st.integers(max_value=2), st.sampled_from([2.5, 8.0, "8", True, None, NAN, 10**8])))
        return "grid.nz", value, ("grid.nz",), ALL
    if choice == 1:
        return "physics.C", draw(_bad_number()), ("physics.C",), ALL
    if choice == 2:
        return "physics.D", draw(_bad_number()), ("physics.D",), ALL
    if choice == 3:
        value = draw(st.one_of(_bad_number(positive=True), st.floats(1.0001e9, 1e300)))
        return "time.t_end", value, ("time.t_end",), ALL
    if choice == 4:
        value = draw(st.sampled_from([[], [t, 0.5 * t], [0.5 * t, 0.5 * t], [-0.1 * t - 1e-9], [0.0, 1.5 * t + 1e-9],
                                      [0.0, NAN], "0, 1", [[0.0]], 0.5 * t]))
        return "time.outputs", value, ("time.outputs",), ALL
    if choice == 5 and scene.outputs is not None and scene.outputs[-1] > 0:  # t_end below the outputs
        return "time.t_end", scene.outputs[-1] * 0.5, ("time.outputs",), TABLE
    if choice == 6:
        value = draw(st.sampled_from([[], [0.0], [-0.5], [1.5], [0.5, 0.5], [0.8, 0.4], [NAN], "0.5", 0.5,
                                      [0.5, "1"], [True], [INF]]))
        return "sizes.values", value, ("sizes.values",), ALL
    if choice == 7 and bins:
        key = draw(st.sampled_from(["sizes.s_min", "sizes.s_max", "sizes.ns"]))
        if key == "sizes.ns":
            value = draw(st.one_of(st.integers(max_value=0), st.sampled_from([1.5, "2", True, NAN, 10**7])))
            return key, value, (key,), ALL
        other = scene.s_max if key == "sizes.s_min" else scene.s_min  # equal ends: an empty range
        value = draw(st.one_of(_bad_number(none=False), st.sampled_from([0.0, 1.5, other])))
        return key, value, (key, "s_max") if key == "sizes.s_max" else (key,), ALL
    if choice == 8 and not bins:  # bins beside discrete sizes
        return "sizes.s_min", 0.1, ("sizes.values",), TABLE
    if choice == 9 and bins:  # a missing bin field
        return "sizes." + draw(st.sampled_from(["s_min", "s_max", "ns"])), "DELETE", ("sizes.values",), TABLE
    if choice == 10:
        return "mixture.kind", draw(_not_one_of(MIXTURES, none=False)), ("mixture.kind",), ALL
    if choice == 11:  # a kind whose composition field is missing, or beside another's field
        kind = draw(st.sampled_from(sorted(COMPOSITION.values())))
        field = next(f for f, k in COMPOSITION.items() if k == kind)
        if scene.mixture == kind:
            return field, "DELETE", (field,), TABLE
        return "mixture.kind", kind, ("mixture.kind", field), ALL
    if choice == 12:
        value = draw(st.one_of(_bad_list(ns, st.one_of(NEGATIVE, NON_FINITE, st.just("x"))),
                               st.sampled_from([[0.0] * ns, [0.6] * ns])))
        return "mixture.fractions", value, ("mixture.fractions",), ALL
    if choice == 13:
        return "mixture.layers", draw(bad_layers(ns)), ("mixture.layers",), ALL
    if choice == 14:
        return "mixture.phi", draw(bad_phi(nz, ns)), ("mixture.phi",), ALL
    if choice == 15:
        return "mixture.normalise", draw(st.sampled_from(["yes", 1, 0, None, NAN])), ("mixture.normalise",), ALL
    if choice == 16:
        value = draw(_bad_list(ns, st.one_of(NEGATIVE, NON_FINITE, st.just(0.0), st.just("x"))))
        return "physics.density", value, ("physics.density",), ALL
    if choice == 17 and not rheology:  # one of the three alone
        key = draw(st.sampled_from(["physics.theta", "physics.mu_c", "physics.k"]))
        value = draw(st.one_of(st.floats(0.1, 1.0), _bad_number(none=False)))
        return key, value, ("physics.theta, physics.mu_c and physics.k", key), ALL
    if choice == 17:  # a bad one of the three
        key = draw(st.sampled_from(["physics.theta", "physics.mu_c", "physics.k"]))
        extra = {"physics.theta": st.sampled_from([90.0, 120.0]),
                 "physics.mu_c": st.floats(math.tan(math.radians(scene.theta)), 10.0),
                 "physics.k": st.just(0.0)}[key]
        value = draw(st.one_of(_bad_number(none=False, positive=key != "physics.mu_c"), extra))
        return key, value, (key,), ALL
    if choice == 18:  # tan(10 deg) = 0.18 <= mu_c: no flow
        return "physics.rheology", {"theta": 10.0, "mu_c": 0.5, "k": 1.0}, ("physics.mu_c",), TABLE
    if choice == 19:
        return "physics.shear", draw(_not_one_of(("bagnold", "uniform"))), ("physics.shear",), ALL
    if choice == 20:
        value = draw(st.sampled_from([{"bogus": {}}, {"bogus": {"a": 1.0}}, 5, "terms", [5], {"x": 1}]))
        return "physics.terms", value, ("physics.terms",), ALL
    if choice == 21:
        return "numerics.limiter", draw(_not_one_of(LIMITERS)), ("numerics.limiter",), ALL
    if choice == 22:
        return "numerics.flux", draw(_not_one_of(("consistent", "paper"))), ("numerics.flux",), ALL
    if choice == 23:
        value = draw(_not_one_of(MANUFACTURED, none=False))
        return "verification.manufactured", value, ("verification.manufactured",), ALL
    if choice == 24 and scene.manufactured is None and scene.mixture != "uniform":
        return "verification.manufactured", MANUFACTURED[0], ("mixture.kind",), TABLE
    if choice == 25:
        key = draw(st.sampled_from(["name", "description"]))
        return key, draw(st.sampled_from([5, None, ["a"], b"a"])), (key,), ALL
    if choice == 26:  # an unknown key in a known section, or an unknown section
        key = draw(st.sampled_from(["physics.c", "physics.Diffusion", "grid.nx", "time.tend", "numerics.cfl",
                                    "gird.nz", "mixture.kinds", "sizes.value"]))
        return key, 1.0, (key,), ("dict", "override")
    # a known section that is not a table
    key = draw(st.sampled_from(["grid", "sizes", "mixture", "physics", "time", "numerics", "verification"]))
    return key, draw(st.sampled_from([5, "x", [1, 2]])), (f"{key}: must be a table",), ("dict",)


def _apply(table: dict, key: str, value) -> dict:
    """``table`` (a scene's TOML layout) with ``key`` set to ``value`` (removed for ``DELETE``)."""
    out = {sec: dict(body) if isinstance(body, dict) else body for sec, body in table.items()}
    sec, _, leaf = key.rpartition(".")
    if key == "physics.rheology":
        out.setdefault("physics", {}).update(value)
    elif key in COMPOSITION and value != "DELETE":
        out["mixture"] = {"kind": COMPOSITION[key], leaf: value}
        out.pop("verification", None)
    elif key == "sizes.values":
        out["sizes"] = {"values": value}
    elif not sec:
        out[leaf] = value
    elif value == "DELETE":
        out[sec].pop(leaf)
    else:
        out.setdefault(sec, {})[leaf] = value
    return out


def _apply_fields(fields: dict, key: str, value) -> dict:
    """The keyword arguments ``fields`` of ``Scene`` with the field of ``key`` set as :func:`_apply` sets it."""
    out = dict(fields)
    leaf = key.rpartition(".")[2]
    field = {"sizes.values": "sizes", "mixture.kind": "mixture"}.get(key, leaf)
    if key == "physics.rheology":
        out.update(value)
    elif key in COMPOSITION:
        for f in ("fractions", "layers", "phi", "normalise", "manufactured"):
            out.pop(f, None)
        out["mixture"] = COMPOSITION[key]
        if value != "DELETE":
            out[field] = value
    elif key == "sizes.values":
        out = {f: v for f, v in out.items() if f not in ("s_min", "s_max", "ns")}
        out["sizes"] = value
    elif value == "DELETE":
        out.pop(field)
    else:
        out[field] = value
    return out


def _override(scene, key, value):
    """``scene.override`` with ``key`` set; a composition field with normalisation off and no manufactured solution."""
    changes = {key: value}
    if key in COMPOSITION:
        changes = {"mixture.normalise": False, "verification.manufactured": None, **changes}
    return scene.override(changes)


def _refused(build, names):
    """``build()`` raises a ValueError naming one of ``names``; anything else escapes and fails."""
    with pytest.raises(ValueError) as info:
        build()
    message = str(info.value)
    assert any(name in message for name in names), (names, message)


def _check_invalid_scene(fields, data):
    scene = pm.Scene(**fields)
    key, value, names, routes = data.draw(corruption(scene))
    route = data.draw(st.sampled_from(routes))
    if route == "dict":
        table = _apply(scene.to_dict(), key, value)
        _refused(lambda: pm.Scene.from_dict(table), names)
    elif route == "kwargs":
        changed = _apply_fields(fields, key, value)
        _refused(lambda: pm.Scene(**changed), names)
    else:
        _refused(lambda: _override(scene, key, value), names)


@given(fields=scene_fields(), data=st.data())
@_budget(INVALID_SCENES)
def test_invalid_scene_raises_value_error_naming_the_field(fields, data):
    _check_invalid_scene(fields, data)


@pytest.mark.slow
@given(fields=scene_fields(), data=st.data())
@_budget(SLOW_FACTOR * INVALID_SCENES)
def test_invalid_scene_raises_value_error_naming_the_field_long(fields, data):
    _check_invalid_scene(fields, data)


@pytest.mark.parametrize("build, name", [
    (lambda s: pm.Scene(**{**s, "colour": "red"}), "colour"),
    (lambda s: pm.Scene(3, **s), "keyword"),
    (lambda s: pm.Scene(**s).replace(colour="red"), "colour"),
    (lambda s: pm.Scene(**s).override({"physics.colour": 1.0}), "physics.colour"),
    (lambda s: pm.Scene(**s).override([("physics.C", 1.0)]), "overrides"),
    (lambda s: pm.Scene.from_dict([("grid", {"nz": 8})]), "scene"),
    (lambda s: pm.Scene.builtin("no-such-scene"), "no-such-scene"),
])
def test_unknown_fields_and_bad_containers_are_named(build, name):
    fields = {"nz": 5, "sizes": [0.5, 1.0], "t_end": 0.1}
    _refused(lambda: build(fields), (name,))


# -- invalid arguments of solve -----------------------------------------------------------------

def _bad_real(low, high, closed_high, none=True):
    """A value a ``(low, high)`` (or ``(low, high]``) option refuses (None: the default, for rtol and atol)."""
    above = st.floats(min_value=high, exclude_min=closed_high, allow_nan=False, allow_infinity=False)
    return st.one_of(st.floats(max_value=low, allow_nan=False, allow_infinity=False), above,
                     NON_FINITE, st.sampled_from(["0.1", True, [0.1], *([None] if none else [])]))


BAD_INTEGER = st.one_of(st.integers(max_value=0), st.sampled_from([1.5, "10", True, None, NAN]))

#: per method: option name -> values it refuses
BAD_OPTIONS = {
    "tvd": {"cfl": _bad_real(0.0, 1.0, True), "max_steps": BAD_INTEGER,
            "rtol": st.just(1e-3), "atol": st.just(1e-6), "backend": st.sampled_from(["jax", "gpu", 1]),
            "foo": st.just(1)},
    "cvode": {"rtol": st.one_of(_bad_real(0.0, 1.0, False, none=False), st.floats(1e-300, 1e-14)),
              "atol": _bad_real(0.0, 1.0, False, none=False), "max_steps": BAD_INTEGER,
              "lmm": st.sampled_from(["bdf", "Gear", 1, None]), "backend": st.sampled_from(["gpu", 1, None]),
              "nonnegative": st.sampled_from([1, 0, "yes", None]), "cfl": st.just(0.4)},
    "scipy-bdf": {"rtol": st.one_of(_bad_real(0.0, 1.0, False, none=False), st.floats(1e-300, 1e-14)),
                  "atol": _bad_real(0.0, 1.0, False, none=False), "max_steps": BAD_INTEGER,
                  "backend": st.sampled_from(["gpu", 1]), "nonnegative": st.just(True), "cfl": st.just(0.4)},
}


@st.composite
def bad_solve_call(draw, scene):
    """``(method, keyword arguments of solve, names one of which the message must hold)``."""
    method = draw(st.sampled_from(sorted(BAD_OPTIONS)))
    t = scene.t_end
    which = draw(st.sampled_from(["option", "option", "t_eval", "steady_tol", "progress", "method", "scene"]))
    if which == "option":
        name = draw(st.sampled_from(sorted(BAD_OPTIONS[method])))
        return method, {name: draw(BAD_OPTIONS[method][name])}, (name,)
    if which == "t_eval":
        value = draw(st.sampled_from([[t, 0.0], [0.0, 0.0], [-1e-3 * t - 1e-9, t], [0.0, t * 1.5 + 1e-9],
                                      [0.0, NAN], [0.0, INF], [], [[0.0, t]], "abc", [[0.0], [t, 1.0]], [None],
                                      {"t": 0.0}]))
        return method, {"t_eval": value}, ("t_eval",)
    if which == "steady_tol":
        return method, {"steady_tol": draw(_bad_number(positive=True, none=False))}, ("steady_tol",)
    if which == "progress":
        return method, {"progress": draw(st.sampled_from([5, "print", [print]]))}, ("progress",)
    if which == "method":
        # None is the default (tvd, or the cheapest method for error=) and "auto" a choice: both valid
        return draw(_not_one_of((*pm.METHODS, "auto"), none=False)), {}, ("method",)
    return method, {"scene": draw(st.sampled_from([scene.to_dict(), "paper-fig2", None]))}, ("scene",)


def _check_bad_solve(fields, data):
    scene = pm.Scene(**fields)
    method, kw, names = data.draw(bad_solve_call(scene))
    target = kw.pop("scene", scene)
    _refused(lambda: pm.solve(target, method, **kw), names)


@given(fields=scene_fields(), data=st.data())
@_budget(INVALID_OPTIONS)
def test_invalid_solve_argument_raises_value_error_naming_it(fields, data):
    _check_bad_solve(fields, data)


@pytest.mark.slow
@given(fields=scene_fields(), data=st.data())
@_budget(SLOW_FACTOR * INVALID_OPTIONS)
def test_invalid_solve_argument_raises_value_error_naming_it_long(fields, data):
    _check_bad_solve(fields, data)
