"""Exceptions raised by polyseg_mol."""


class SceneError(ValueError):
    """A scene (or a value given for one of its fields) is invalid.

    The message names the field and what is allowed.
    """


class SolverError(RuntimeError):
    """A time integrator failed before reaching the requested end time.

    The message names the method, the time reached, the last step size, the
    likely cause, the solver statistics and a suggestion; no truncated result
    is returned.  Each is also an attribute: ``method``, ``t_reached``,
    ``step`` (None before the first step), ``reason``, ``cause`` (None where
    nothing is known beyond the reason), ``stats`` and ``suggestion``.
    """

    def __init__(self, method, t_reached, stats, reason, suggestion, cause=None, step=None):
        self.method = method
        self.t_reached = t_reached
        self.stats = dict(stats)
        self.reason = reason
        self.suggestion = suggestion
        self.cause = cause
        self.step = step
        shown = ", ".join(f"{k}={v}" for k, v in self.stats.items() if k != "wall_time")
        last = f" (last step {step:.3g})" if step else ""
        why = f" Likely cause: {cause}." if cause else ""
        super().__init__(
            f"method {method!r} failed at t = {t_reached:.6g}: {reason}{last}.{why} "
            f"[{shown}]. Suggestion: {suggestion}"
        )
