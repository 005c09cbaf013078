"""What a :class:`~polyseg_mol.Result` records beyond its run: error estimates and automatic choices.

Plain frozen records that pickle, compare equal field by field, and go to
and from JSON (``to_dict`` / ``from_dict``), which is how a saved result
stores them (the ``error_estimate`` and ``choice`` attributes of its file).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class EstimatePart:
    """One part of an error estimate: the time or the space discretisation's error.

    Attributes
    ----------
    value : float or None
        The estimated error in the estimate's norm; None where the
        estimate's assumptions fail, and ``note`` says which.
    how : str
        How it was obtained, in one sentence (the extra runs and the formula).
    order : float or None
        The order of convergence the formula used (nominal or observed).
    observed_order : float or None
        The order observed from the extra runs, where they give one.
    note : str
        Why there is no number, or what limits the one given.
    runs : tuple of dict
        The extra runs: ``method``, their settings (``rtol``, ``cfl``,
        ``nz``), ``wall_time`` and ``steps``.
    wall_time : float
        Seconds the extra runs took together (compilation excluded).
    cost : float or None
        ``wall_time`` over the estimated run's own wall time.
    """

    value: float | None
    how: str
    order: float | None = None
    observed_order: float | None = None
    note: str = ""
    runs: tuple = ()
    wall_time: float = 0.0
    cost: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "runs", tuple(dict(r) for r in self.runs))

    @property
    def reliable(self) -> bool:
        """Whether the part gives a number (its assumptions held)."""
        return self.value is not None

    def to_dict(self) -> dict:
        """The part as JSON-ready data."""
        return {**asdict(self), "runs": [dict(r) for r in self.runs]}

    @classmethod
    def from_dict(cls, data: dict) -> EstimatePart:
        """The part :meth:`to_dict` gave."""
        return cls(**{**data, "runs": tuple(data.get("runs", ()))})

    def __str__(self) -> str:
        number = "no estimate" if self.value is None else f"{self.value:.3g}"
        return f"{number} ({self.how}{'; ' + self.note if self.note else ''})"


@dataclass(frozen=True)
class ErrorEstimate:
    """The estimated error of a run, its time and space parts apart.

    Attributes
    ----------
    norm : str
        ``"max"``, ``"l1"`` or ``"l2"`` over z and s, the largest over the
        outputs (as :func:`~polyseg_mol.exact.error` and the work-precision
        study measure).
    time, space : EstimatePart or None
        The parts; None where not asked for.
    quantity : str
        What is compared: ``"phi"``.
    """

    norm: str
    time: EstimatePart | None = None
    space: EstimatePart | None = None
    quantity: str = "phi"

    @property
    def total(self) -> float | None:
        """The sum of the parts asked for (a bound on their combined error by the triangle inequality);
        None where one of them has no number."""
        parts = [p for p in (self.time, self.space) if p is not None]
        if not parts or any(p.value is None for p in parts):
            return None
        return float(sum(p.value for p in parts))

    def to_dict(self) -> dict:
        """The estimate as JSON-ready data."""
        return {"norm": self.norm, "quantity": self.quantity,
                "time": None if self.time is None else self.time.to_dict(),
                "space": None if self.space is None else self.space.to_dict()}

    @classmethod
    def from_dict(cls, data: dict) -> ErrorEstimate:
        """The estimate :meth:`to_dict` gave."""
        parts = {k: None if data.get(k) is None else EstimatePart.from_dict(data[k]) for k in ("time", "space")}
        return cls(norm=data["norm"], quantity=data.get("quantity", "phi"), **parts)

    def __str__(self) -> str:
        lines = [f"error estimate ({self.norm} norm of {self.quantity}, largest over the outputs)"]
        for name in ("time", "space"):
            part = getattr(self, name)
            if part is not None:
                lines.append(f"  {name}: {part}")
        return "\n".join(lines)


@dataclass(frozen=True)
class Attempt:
    """One run an automatic choice made.

    Attributes
    ----------
    method : str
    options : dict
        Its settings (``rtol``, ``atol``, ``cfl``, ``nz``, limiter, ...).
    status : str
        ``"ok"``; ``"missed"`` (it ran, but its estimated error was above the
        request); ``"solver_error"`` (it raised a SolverError); ``"refused"``
        (the method refused the scene before any work).
    message : str
        The error's message, or why the attempt was made.
    wall_time : float or None
    estimate : float or None
        Its estimated error, where one was made.
    """

    method: str
    options: dict = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    wall_time: float | None = None
    estimate: float | None = None

    def to_dict(self) -> dict:
        """The attempt as JSON-ready data."""
        return asdict(self)


@dataclass(frozen=True)
class MethodChoice:
    """How ``method="auto"`` or ``solve(..., error=...)`` chose the run a Result holds.

    Attributes
    ----------
    request : str
        ``"auto"`` or ``"error"``.
    method : str
        The method of the run returned.
    options : dict
        Its settings.
    reason : str
        Why this method and these settings, in a sentence or two.
    target : float or None
        The requested error (``error=``).
    space : bool
        Whether the grid was chosen too (``space=True``).
    attempts : tuple of Attempt
        Every run made, in order, the returned one last.
    """

    request: str
    method: str
    options: dict
    reason: str
    target: float | None = None
    space: bool = False
    attempts: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "attempts", tuple(a if isinstance(a, Attempt) else Attempt(**a)
                                                   for a in self.attempts))

    def to_dict(self) -> dict:
        """The choice as JSON-ready data."""
        return {**asdict(self), "attempts": [a.to_dict() for a in self.attempts]}

    @classmethod
    def from_dict(cls, data: dict) -> MethodChoice:
        """The choice :meth:`to_dict` gave."""
        return cls(**data)

    def __str__(self) -> str:
        request = self.request if self.target is None else f"{self.request} {self.target:.3g}"
        lines = [" ".join(filter(None, (f"{request}: {self.method}", plain_options(self.options),
                                        f"-- {self.reason}")))]
        for i, a in enumerate(self.attempts, 1):
            extra = "" if a.estimate is None else f", estimated error {a.estimate:.3g}"
            wall = "" if a.wall_time is None else f", {a.wall_time:.3g} s"
            message = f": {a.message}" if a.message else ""
            words = " ".join(filter(None, (f"  attempt {i}: {a.method}", plain_options(a.options), a.status)))
            lines.append(f"{words}{wall}{extra}{message}")
        return "\n".join(lines)


def plain_options(options: dict) -> str:
    """``options`` as ``key=value`` words."""
    return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in options.items())


def plain(value):
    """A numpy scalar as the Python number JSON can write."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"options: {value!r} ({type(value).__name__}) cannot be saved")


def stored(value):
    """A stored statistic as ``solve`` gives it: NaN (``"n/a"`` in older files) as None, numpy numbers as
    int or float."""
    if isinstance(value, str):
        return None if value == "n/a" else value
    if isinstance(value, (float, np.floating)) and math.isnan(value):
        return None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def same(a, b) -> bool:
    """Equal, with NaN equal to NaN, through dicts, tuples and lists."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)
