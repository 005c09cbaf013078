"""Exceptions raised by polyseg_mol."""


class SceneError(ValueError):
    """A scene (or a value given for one of its fields) is invalid.

    The message names the field and what is allowed.
    """


class SolverError(RuntimeError):
    """A time integrator failed before reaching the requested end time.

    The message names the method, the time reached, the solver statistics and
    a suggestion; no truncated result is returned.
    """

    def __init__(self, method, t_reached, stats, reason, suggestion):
        self.method = method
        self.t_reached = t_reached
        self.stats = dict(stats)
        self.reason = reason
        self.suggestion = suggestion
        shown = ", ".join(f"{k}={v}" for k, v in self.stats.items() if k != "wall_time")
        super().__init__(
            f"method {method!r} failed at t = {t_reached:.6g}: {reason} "
            f"[{shown}]. Suggestion: {suggestion}"
        )
