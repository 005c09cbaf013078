"""The likely cause of an integrator's failure, in words, from what the run knows.

Each failure kind has a cause that is always true of it; where the run's
settings point at a specific culprit (sharp fronts under Newton's method: no
diffusion and a limited reconstruction) the cause names it.  (A tolerance
below float64's resolution never gets this far: the ``rtol`` option refuses
it before any work, :data:`~._options.FLOAT64_RTOL`.)
"""

from __future__ import annotations

#: what to try where sharp fronts meet a limited reconstruction under Newton's method: of the
#: limiters, upwind recovers most of the stability set's D = 0 failures (docs/integrators.md)
UPWIND_HINT = "set numerics.limiter = upwind (first order, nothing switches at the fronts) or add diffusion"

#: the failure kinds that sharp fronts cause a Newton method
NEWTON_KINDS = ("error_test", "convergence", "stagnation", "singular")


def limiter(model) -> str | None:
    """The limiter of the first term that declares a :attr:`~polyseg_mol.model._term.Term.reconstruction`
    other than upwind (else upwind, where one declares it), or None where none reconstructs."""
    names = [term.reconstruction for term in model.terms if term.reconstruction is not None]
    return next((name for name in names if name != "upwind"), names[0] if names else None)


def sharp_fronts(model) -> bool:
    """No diffusion and a limited reconstruction: fronts stay one cell wide and the reconstruction
    switches branch across them (every limiter but upwind has a kink at r = 0)."""
    name = limiter(model)
    diffusive = any(term.diffusivity > 0 for term in model.terms)
    return name is not None and name != "upwind" and not diffusive


def uses_newton(stepper) -> bool:
    """Whether the method solves implicit stages by Newton's method (its declared ``newton``)."""
    return stepper.newton


def _culprits(stepper, newton: bool) -> list[str]:
    found = []
    if newton and sharp_fronts(stepper.model):
        found.append(f"without diffusion the fronts stay sharp and the {limiter(stepper.model)} reconstruction "
                     "switches branch across them, so the Newton matrix jumps there")
    return found


def newton_hint(stepper) -> str | None:
    """An extra suggestion for a Newton method's failure where :func:`sharp_fronts` holds, or None."""
    return UPWIND_HINT if uses_newton(stepper) and sharp_fronts(stepper.model) else None


#: how the back ends' suggestions word the advice of a smooth limiter -> what is left without it
_SMOOTH = "use a smooth limiter (vanalbada)"
_WITHOUT_SMOOTH = ((f", {_SMOOTH},", ","), (f" or {_SMOOTH}", ""), (f"{_SMOOTH}, or ", "use "),
                   (f"{_SMOOTH} or ", "use "), (f"{_SMOOTH}, ", ""))


def without_smooth_limiter(text: str) -> str:
    """``text`` without its advice to use a smooth limiter, the rest of the sentence kept."""
    for old, new in _WITHOUT_SMOOTH:
        text = text.replace(old, new)
    return text


def suggestion(kind: str | None, stepper, text: str) -> str:
    """What to try after a failure of ``kind``, from the back end's suggestion ``text``.

    Where a Newton method fails at sharp fronts (:func:`newton_hint`), the
    upwind reconstruction leads: it is the one limiter that does not switch
    branch at ``r = 0``, and it recovers the failures a smooth limiter does
    not (fines over coarse grains without diffusion: ``ida`` fails with
    ``vanalbada`` as with ``superbee``, and passes with ``upwind``), so the
    smooth-limiter advice is dropped there.  It is dropped too where the run
    already uses ``vanalbada``.
    """
    hint = newton_hint(stepper) if kind in NEWTON_KINDS else None
    if _SMOOTH in text and (hint or limiter(stepper.model) == "vanalbada"):
        text = without_smooth_limiter(text)
    return f"{hint}; or {text}" if hint else text


def likely_cause(kind: str, stepper) -> str:
    """Why a failure of ``kind`` happened to ``stepper``'s run, in one sentence.

    ``kind`` is one of ``error_test``, ``convergence``, ``stagnation``,
    ``singular``, ``nonfinite``, ``explicit_cost``, ``steps``, ``backend``.
    """
    culprits = _culprits(stepper, newton=uses_newton(stepper))
    base = {
        "error_test": "the local error cannot be brought within tolerance: a front too sharp for the step",
        "convergence": "Newton's iteration does not converge: the Jacobian misleads it at this step",
        "stagnation": "stiffness or a non-smooth right-hand side holds the error control at steps far below t",
        "singular": ("the Newton matrix could not be factorised: its finite-difference Jacobian broke down "
                     "(scipy widens a difference increment where the RHS does not respond to it, until the "
                     "perturbed state overflows)"),
        "nonfinite": ("an unstable step: cfl beyond the limiter's bound, or an implicit step outside the "
                      "physical range where the face means divide by a vanishing sbar"),
        "explicit_cost": ("the explicit step is bounded by the fastest segregation velocity and by diffusion "
                          "(dt <= cfl / (max|v| / dz + 2 D / dz^2)), whatever the accuracy needed"),
        "steps": "the run needs more steps than max_steps allows",
        "backend": "the back end stopped with an error of its own (its message is the reason above)",
    }[kind]
    return "; ".join([base, *culprits])
