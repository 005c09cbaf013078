"""How an integration fails: the failure an integrator raises, back-end errors, missing back ends.

An integrator raises :class:`StepFailure` from ``start`` or ``advance``;
the loop (:mod:`._loop`) turns it into a :class:`~polyseg_mol.SolverError`.
The adapters turn what their back end raises inside a step
(:data:`BACKEND_ERRORS`) into a :class:`StepFailure` with
:func:`backend_failure`; a back end that is not installed is a
:class:`BackendNotInstalled` naming the package, before any step.  numpy's
floating-point errors inside a run are counted by
:class:`FloatingPointErrors` instead of warned about one by one.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

NONFINITE = dict(reason="the state became NaN or infinite",
                 suggestion="lower cfl or loosen rtol/atol, use a smooth limiter (vanalbada), or check the scene",
                 kind="nonfinite")

#: what a back end raises from inside a step: SUNDIALS' and SuperLU's RuntimeError, JAX's runtime errors
#: (XlaRuntimeError, equinox's checks: RuntimeErrors), LAPACK's LinAlgError (a ValueError), FloatingPointError
BACKEND_ERRORS = (RuntimeError, ValueError, ArithmeticError)
#: the distribution that provides a back end's module, where its name differs
DISTRIBUTIONS = {"sksundae": "scikit-sundae"}


class StepFailure(Exception):
    """Raised by an integrator's ``start`` or ``advance``: why it stopped, and what to try.

    The loop turns it into a :class:`~polyseg_mol.SolverError` with the
    run's statistics and, where ``kind`` is given, the likely cause.

    Parameters
    ----------
    reason : str
        What went wrong, in words.
    suggestion : str
        What to try instead.
    t : float, optional
        The time reached, where it differs from the integrator's ``t``.
    steps : int, optional
        Steps taken in the failing call and not yet returned to the loop.
    kind : str, optional
        ``"error_test"``, ``"convergence"``, ``"stagnation"``,
        ``"singular"``, ``"nonfinite"``, ``"explicit_cost"``, ``"steps"`` or
        ``"backend"`` (the back end raised an error of its own): the
        failure's kind, from which the cause is inferred.

    Notes
    -----
    Raise it ``from`` the back end's exception, where there is one: the
    ``SolverError`` keeps it as its ``__cause__``.
    """

    def __init__(self, reason, suggestion, t=None, steps=0, kind=None):
        super().__init__(reason)
        self.reason, self.suggestion, self.t, self.steps, self.kind = reason, suggestion, t, steps, kind


def backend_failure(where: str, exc: BaseException, t=None, steps=0) -> StepFailure:
    """The :class:`StepFailure` of an exception ``exc`` raised inside a back end's step (``where``:
    ``"scikit-sundae's CVODE"``, ...): its type and the first line of its message are the reason,
    and a singular matrix is told apart from the rest.  Raise it ``from exc``."""
    lines = [line for line in str(exc).splitlines() if line.strip()]
    text = lines[0].strip()[:300] if lines else "no message"
    reason = f"{where} raised {type(exc).__name__}: {text}"
    if "singular" in text.lower():
        return StepFailure(reason, "use cvode-sparse (an exact Jacobian), or loosen rtol/atol", t=t, steps=steps,
                           kind="singular")
    return StepFailure(reason, "use another method (cvode-gmres, cvode-sparse, or an explicit tvd scheme), or "
                       "loosen rtol/atol", t=t, steps=steps, kind="backend")


class BackendNotInstalled(ImportError, ValueError):
    """A method's back end is not installed: an :class:`ImportError` naming the package to install.

    Also a :class:`ValueError`, like every refusal before any work (the
    command line reports it as one, with exit status 2).
    """


def not_installed(method: str, exc: ModuleNotFoundError) -> BackendNotInstalled:
    """The :class:`BackendNotInstalled` of ``method`` whose import raised ``exc``; raise it ``from exc``."""
    module = (exc.name or "?").partition(".")[0]
    dist = DISTRIBUTIONS.get(module, module)
    return BackendNotInstalled(f"method {method!r} needs the {dist} package (module {module!r}), which is not "
                               f"installed: pip install {dist}", name=module)


class FloatingPointErrors:
    """numpy's floating-point errors inside a run, counted by kind (``np.errstate`` calls it).

    Attributes
    ----------
    counts : collections.Counter
        ``"overflow"``, ``"invalid value"``, ``"divide by zero"`` -> count.
    """

    def __init__(self):
        self.counts = Counter()

    def __call__(self, kind, flag):
        self.counts[kind] += 1

    def counting(self):
        """The ``np.errstate`` under which errors are counted here instead of warned about."""
        return np.errstate(divide="call", over="call", invalid="call", call=self)

    def summary(self) -> str | None:
        """``"531 floating-point errors (overflow 412, invalid value 119)"``, or None where there were none."""
        total = sum(self.counts.values())
        if not total:
            return None
        kinds = ", ".join(f"{kind} {n}" for kind, n in self.counts.most_common())
        return f"{total} floating-point error{'s' if total > 1 else ''} ({kinds})"
