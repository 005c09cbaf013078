"""``sensitivity``: derivatives of a run's phi, sbar or segregation time with respect to scene parameters.

Two ways, chosen by the method:

- ``tvd``, ``tvd-ssprk2``, ``tvd-ssprk3`` (the default; or their ``-jax``
  names): forward-mode automatic differentiation of the compiled TVD loop
  (:mod:`._tvd_ad`): the exact derivatives of what that scheme computes, step
  sizes included; the segregation time is the scheme's own crossing,
  differentiated with the run.
- ``cvode``: the forward sensitivity equations ``dS_k/dt = f_y S_k + f_p dp_k``
  integrated with the state by CVODE, every product taken by JAX forward mode
  on the one right-hand side (:mod:`._forward`).  Their error is controlled
  with the state's, so they converge to the derivatives of the
  continuous-in-time solution as ``rtol`` falls; the segregation time's
  derivative follows from the implicit-function theorem at the crossing
  (:mod:`._crossing`).  Where the limiter switches branches (superbee) the
  sensitivities' right-hand side has a jumping Jacobian, and they take many
  more steps than the state alone.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

import numpy as np

from .._run import _output_times, check_positive, check_scene
from ._parameters import Problem, problem_of
from ._trajectory import Trajectory

QUANTITIES = ("phi", "sbar", "segregation_time")
#: method -> (engine module, the scheme it runs)
ENGINES = {"cvode": ("._forward", "cvode"),
           **{name: ("._tvd_ad", name) for name in ("tvd", "tvd-ssprk2", "tvd-ssprk3")},
           **{f"{name}-jax": ("._tvd_ad", name) for name in ("tvd", "tvd-ssprk2", "tvd-ssprk3")}}
#: engine module -> the module of its segregation time's derivative (a TVD scheme's own crossing, differentiated
#: with its run; cvode's by the implicit-function theorem)
CROSSINGS = {"._forward": "._crossing", "._tvd_ad": "._tvd_ad"}
DEFAULT_RTOL, DEFAULT_ATOL = 1e-8, 1e-10


def engine(method: str):
    """The engine module of ``method`` (its ``integrate(problem, scheme, t_eval, settings)``) and its scheme."""
    if method not in ENGINES:
        raise ValueError(f"method: derivatives are computed for {', '.join(ENGINES)}; got {method!r}")
    module, scheme = ENGINES[method]
    return importlib.import_module(module, __package__), scheme


def settings_of(method: str, rtol, atol, cfl) -> dict:
    """The engine's settings: ``rtol``/``atol`` for ``cvode``, ``cfl`` for the TVD schemes."""
    adaptive = ENGINES[method][1] == "cvode"
    if adaptive:
        if cfl is not None:
            raise ValueError(f"cfl: method {method!r} is adaptive; control its accuracy with rtol/atol")
        return {"rtol": DEFAULT_RTOL if rtol is None else check_positive("rtol", rtol),
                "atol": DEFAULT_ATOL if atol is None else check_positive("atol", atol)}
    if rtol is not None or atol is not None:
        raise ValueError(f"rtol/atol: method {method!r} is explicit and has no tolerances; control its "
                         "accuracy with cfl")
    if cfl is None:  # the scheme's own default, so that a derivative is of what pm.solve runs
        from ..integrators import get_integrator

        return {"cfl": float(get_integrator(method).defaults()["cfl"])}
    return {"cfl": check_positive("cfl", cfl)}


@dataclass(frozen=True, eq=False)
class Sensitivity:
    """A quantity of a run and its derivatives with respect to named scene parameters.

    Attributes
    ----------
    scene : Scene
    quantity : {"phi", "sbar", "segregation_time"}
    params : tuple of str
        The parameters, in the order of :attr:`derivatives`.
    values : dict
        Each parameter's value in the scene.
    method : str
    t : ndarray, shape (nt,)
        Output times (for ``segregation_time``, the one crossing time).
    value : ndarray
        The quantity: ``(nt, nz, ns)`` for phi, ``(nt, nz)`` for sbar, ``()`` for the segregation time.
    derivatives : ndarray, shape (P, *value.shape)
        ``d value / d params[k]``.
    stats : dict
        The cost: ``steps``, ``rhs_evals`` (evaluations of the augmented right-hand side, or of the
        scheme's stages), ``jac_evals``, ``wall_time``, ``compile_time``.
    """

    scene: object
    quantity: str
    params: tuple[str, ...]
    values: dict
    method: str
    t: np.ndarray
    value: np.ndarray
    derivatives: np.ndarray
    stats: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        """The derivative with respect to parameter ``name``."""
        if name not in self.params:
            raise KeyError(f"{name!r}: not one of this sensitivity's parameters {self.params}")
        return self.derivatives[self.params.index(name)]

    @property
    def jacobian(self) -> np.ndarray:
        """The derivatives as a matrix: one row per entry of :attr:`value` (C order), one column per parameter."""
        return self.derivatives.reshape(len(self.params), -1).T

    def to_xarray(self):
        """The value and derivatives as an ``xarray.Dataset`` (dimension ``param`` for the derivatives)."""
        import xarray as xr

        dims = {"phi": ("t", "z", "s"), "sbar": ("t", "z"), "segregation_time": ()}[self.quantity]
        model_scene = self.scene
        coords = {"param": list(self.params)}
        if dims:
            from ..model._model import Model

            m = Model.from_scene(model_scene)
            coords |= {"t": self.t, "z": m.grid.centres} | ({"s": m.sizes.s} if "s" in dims else {})
        return xr.Dataset({self.quantity: (dims, self.value),
                           f"d_{self.quantity}": (("param", *dims), self.derivatives)},
                          coords=coords, attrs={"method": self.method, "values": str(self.values)})

    def __repr__(self) -> str:
        return (f"Sensitivity({self.quantity!r} of scene {self.scene.name!r} by {self.method}, "
                f"params {self.params}, value shape {self.value.shape})")


def quantity_of(problem: Problem, trajectory: Trajectory, quantity: str):
    """``(value, derivatives)`` of ``phi`` or ``sbar`` from an engine's trajectory."""
    nz, ns = problem.model.nz, problem.model.ns
    phi = trajectory.y.reshape(-1, nz, ns)
    dphi = trajectory.s.reshape(len(problem.params), -1, nz, ns)
    if quantity == "phi":
        return phi, dphi
    s, w = problem.p["s"], problem.p["w"]
    d = np.empty((len(problem.params), *phi.shape[:2]))
    for k in range(len(problem.params)):
        ds, dw = problem.sizes_tangent(k)
        d[k] = dphi[k] @ (w * s) + phi @ (dw * s + w * ds)
    return phi @ (w * s), d


def sensitivity(scene, params=("C", "D"), *, method: str = "tvd-ssprk3", quantity: str = "phi", t_eval=None,
                rtol: float | None = None, atol: float | None = None, cfl: float | None = None,
                tol: float = 0.01) -> Sensitivity:
    """Derivatives of ``quantity`` with respect to the scene parameters ``params``.

    Parameters
    ----------
    scene : Scene
    params : str or sequence of str
        ``"C"``, ``"D"``, ``"sizes[j]"``, ``"s_min"``, ``"s_max"``, ``"fractions[j]"``,
        ``"density[j]"`` (or a comma-separated string of them); see docs/calibration.md.
    method : str
        A TVD scheme (automatic differentiation of its compiled loop; default ``"tvd-ssprk3"``), or
        ``"cvode"`` (the forward sensitivity equations, which converge to the continuous-in-time
        derivatives as ``rtol`` falls, at many more steps than the state alone on limited scenes).
    quantity : {"phi", "sbar", "segregation_time"}
        ``phi`` and ``sbar`` at the output times; the time at which the paper's criterion
        ``int int |dphi/dt| dz ds`` first falls to ``tol``.
    t_eval : sequence of float, optional
        Output times (default the scene's); not used for ``segregation_time``.
    rtol, atol : float, optional
        Tolerances of ``cvode`` on the state and the sensitivities (default 1e-8, 1e-10).
    cfl : float, optional
        The TVD schemes' CFL number (default the scheme's own, as for :func:`~polyseg_mol.solve`).
    tol : float
        The criterion's threshold for ``segregation_time`` (default 0.01).

    Returns
    -------
    Sensitivity

    Raises
    ------
    ValueError
        For a parameter the scene does not have, an unknown method or quantity.
    SolverError
        If the integration fails; or, for ``segregation_time``, if the criterion never falls to ``tol``.
    """
    scene = check_scene(scene)
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity: one of {', '.join(QUANTITIES)}; got {quantity!r}")
    module, scheme = engine(method)
    settings = settings_of(method, rtol, atol, cfl)
    problem = problem_of(scene, params)
    values = {p.name: p.value(scene) for p in problem.params}
    if quantity == "segregation_time":
        tol = check_positive("tol", tol)
        crossing = importlib.import_module(CROSSINGS[ENGINES[method][0]], __package__).crossing
        t_star, dt_star, stats = crossing(problem, scheme, tol, settings)
        return Sensitivity(scene=scene, quantity=quantity, params=problem.names, values=values, method=method,
                           t=np.array([t_star]), value=np.asarray(t_star), derivatives=np.asarray(dt_star),
                           stats=stats)
    trajectory = module.integrate(problem, scheme, _output_times(scene, t_eval), settings)
    value, derivatives = quantity_of(problem, trajectory, quantity)
    return Sensitivity(scene=scene, quantity=quantity, params=problem.names, values=values, method=method,
                       t=trajectory.t, value=value, derivatives=derivatives, stats=trajectory.stats)
