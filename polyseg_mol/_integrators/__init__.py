"""Integrator adapters behind one registry of method names."""

from __future__ import annotations

from ._base import STAT_KEYS, Integrator, RawSolution
from ._cvode import CVODEAdapter
from ._diffrax import DiffraxAdapter
from ._ida import IDAAdapter
from ._scipy import ScipyAdapter
from ._tvd import TVD
from ._tvd_jax import TVDJax

_ADAPTERS: tuple[type[Integrator], ...] = (TVD, TVDJax, CVODEAdapter, IDAAdapter, ScipyAdapter, DiffraxAdapter)

METHODS: dict[str, type[Integrator]] = {name: cls for cls in _ADAPTERS for name in cls.names}

METHOD_DESCRIPTIONS = {
    "tvd": "explicit forward Euler on the limited flux (the paper's scheme, eq. 4.1)",
    "tvd-ssprk2": "explicit SSPRK(2,2), TVD at the same step bound",
    "tvd-ssprk3": "explicit SSPRK(3,3), TVD at the same step bound",
    "tvd-jax": "the paper's forward-Euler TVD scheme with the whole time loop compiled by JAX",
    "tvd-ssprk2-jax": "SSPRK(2,2) TVD with the whole time loop compiled by JAX",
    "tvd-ssprk3-jax": "SSPRK(3,3) TVD with the whole time loop compiled by JAX",
    "cvode": "SUNDIALS CVODE BDF, banded difference-quotient Jacobian",
    "cvode-sparse": "SUNDIALS CVODE BDF, exact coloured-AD Jacobian, sparse LU (SuperLU_MT)",
    "cvode-gmres": "SUNDIALS CVODE BDF, GMRES with JAX Jacobian-vector products and a per-size banded preconditioner",
    "ida": "SUNDIALS IDA on the DAE with face mean sizes as algebraic unknowns, exact sparse Jacobian",
    "diffrax-kvaerno5": "diffrax Kvaerno5 ESDIRK (JAX), block-tridiagonal Newton solve from coloured JVPs",
    "diffrax-kencarp4": "diffrax KenCarp4 IMEX (JAX): advection explicit, diffusion implicit (per-size tridiagonal)",
    "diffrax-tsit5": "diffrax Tsit5 explicit Runge-Kutta (JAX), adaptive",
    "scipy-bdf": "scipy solve_ivp BDF with the Jacobian sparsity pattern (finite differences)",
    "scipy-radau": "scipy solve_ivp Radau IIA with the Jacobian sparsity pattern (finite differences)",
    "scipy-lsoda": "scipy solve_ivp LSODA with the Jacobian bandwidths",
}


def get_integrator(method: str) -> type[Integrator]:
    """The adapter class serving ``method``; a ``ValueError`` lists valid names."""
    try:
        return METHODS[method]
    except (KeyError, TypeError):
        raise ValueError(f"method: unknown method {method!r}; choose one of {', '.join(METHODS)}") from None


__all__ = ["METHODS", "METHOD_DESCRIPTIONS", "STAT_KEYS", "Integrator", "RawSolution", "get_integrator"]
