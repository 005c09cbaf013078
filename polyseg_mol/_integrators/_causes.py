"""The likely cause of an integrator's failure, in words, from what the run knows.

Each failure kind has a cause that is always true of it; where the run's
settings point at a specific culprit (a piecewise-linear limiter under
Newton's method, a tolerance at float64's resolution) the cause names it.
"""

from __future__ import annotations

import numpy as np

#: limiters with corners for r > 0: their Newton matrix jumps where the limiter switches branch
PIECEWISE_LINEAR = ("superbee", "minmod", "mc", "koren")
#: rtol below which float64 cannot resolve the error it asks for
FLOAT64_RTOL = 1e3 * np.finfo(float).eps


def limiter(model) -> str | None:
    """The segregation term's limiter, or None without one."""
    return next((term.limiter for term in model.terms if hasattr(term, "limiter")), None)


def _culprits(stepper, newton: bool) -> list[str]:
    found = []
    rtol = stepper.settings.get("rtol")
    if rtol is not None and rtol < FLOAT64_RTOL:
        found.append(f"rtol = {rtol:g} is near float64's resolution ({np.finfo(float).eps:.1e} relative)")
    name = limiter(stepper.model)
    if newton and name in PIECEWISE_LINEAR:
        found.append(f"the {name} limiter is piecewise linear, so the Newton matrix jumps across its corners")
    return found


def likely_cause(kind: str, stepper) -> str:
    """Why a failure of ``kind`` happened to ``stepper``'s run, in one sentence.

    ``kind`` is one of ``error_test``, ``convergence``, ``stagnation``,
    ``nonfinite``, ``explicit_cost``, ``steps``.
    """
    implicit = stepper.adaptive and not stepper.name.startswith(("diffrax-tsit5", "diffrax-dopri"))
    culprits = _culprits(stepper, newton=implicit)
    base = {
        "error_test": "the local error cannot be brought within tolerance: a front too sharp for the step",
        "convergence": "Newton's iteration does not converge: the Jacobian misleads it at this step",
        "stagnation": "stiffness or a non-smooth right-hand side holds the error control at steps far below t",
        "nonfinite": ("an unstable step: cfl beyond the limiter's bound, or an implicit step outside the "
                      "physical range where the face means divide by a vanishing sbar"),
        "explicit_cost": ("the explicit step is bounded by the fastest segregation velocity and by diffusion "
                          "(dt <= cfl / (max|v| / dz + 2 D / dz^2)), whatever the accuracy needed"),
        "steps": "the run needs more steps than max_steps allows",
    }[kind]
    return "; ".join([base, *culprits])
