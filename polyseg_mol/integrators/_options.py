"""Declared integrator options: a name, a type, a range and a default.

An integrator lists its options as a tuple of :class:`Option` objects; a
value outside its range is a ``ValueError`` naming the option, the method
and what is allowed, raised before any work.
"""

from __future__ import annotations

import abc
import math
import numbers
from dataclasses import dataclass

import numpy as np

#: the smallest meaningful ``rtol``: about 1000 float64 epsilons (2.2204e-13), rounded to the three digits
#: the refusal shows, so that the value it names is accepted.  The local error estimate of an adaptive
#: method is a difference of nearby states and carries round-off of a few hundred epsilons; a tolerance
#: below that cannot be met, only chased with ever smaller steps (or silently raised, as scipy does)
FLOAT64_RTOL = float(f"{1e3 * np.finfo(float).eps:.3g}")


@dataclass(frozen=True)
class Option(abc.ABC):
    """One option of an integrator (abstract: a subclass says what it accepts).

    Parameters
    ----------
    name : str
        The keyword of :func:`polyseg_mol.solve` that sets it.
    default : object
        The value where none is given.
    doc : str
        One line for the docs.
    """

    name: str
    default: object
    doc: str

    @abc.abstractmethod
    def accepts(self, value) -> bool:
        """Whether ``value`` is allowed."""

    @property
    @abc.abstractmethod
    def allowed(self) -> str:
        """What is allowed, for error messages."""

    def validate(self, value, method: str):
        """``value`` converted to the option's type; ``ValueError`` if it is not allowed."""
        if not self.accepts(value):
            raise ValueError(f"option {self.name!r} of method {method!r}: must be {self.allowed}, "
                             f"got {value!r}")
        return self.convert(value)

    def convert(self, value):
        """``value``, already accepted, in the option's type (unchanged by default)."""
        return value


@dataclass(frozen=True)
class Real(Option):
    """A finite real number in ``(low, high)``, or ``(low, high]`` with ``closed_high``.

    Parameters
    ----------
    name, default, doc
        As for :class:`Option`.
    low, high : float
        Exclusive lower bound and upper bound (default unbounded).
    closed_high : bool
        Whether ``high`` itself is allowed (default False).
    """

    low: float = -math.inf
    high: float = math.inf
    closed_high: bool = False

    def accepts(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            return False
        return self.low < value and (value <= self.high if self.closed_high else value < self.high)

    @property
    def allowed(self) -> str:
        return f"a number in ({self.low:g}, {self.high:g}{']' if self.closed_high else ')'}"

    def convert(self, value):
        return float(value)


@dataclass(frozen=True)
class Integer(Option):
    """An integer of at least ``minimum`` (booleans are refused).

    Parameters
    ----------
    name, default, doc
        As for :class:`Option`.
    minimum : int
        The smallest value allowed (default 0).
    """

    minimum: int = 0

    def accepts(self, value) -> bool:
        return not isinstance(value, bool) and isinstance(value, numbers.Integral) and value >= self.minimum

    @property
    def allowed(self) -> str:
        return f"an integer >= {self.minimum}"

    def convert(self, value):
        return int(value)


@dataclass(frozen=True)
class Choice(Option):
    """One of the strings ``choices``.

    Parameters
    ----------
    name, default, doc
        As for :class:`Option`.
    choices : tuple of str
        The values allowed.
    """

    choices: tuple = ()

    def accepts(self, value) -> bool:
        return isinstance(value, str) and value in self.choices

    @property
    def allowed(self) -> str:
        return "one of " + ", ".join(repr(c) for c in self.choices)


@dataclass(frozen=True)
class Flag(Option):
    """True or False (nothing else, not even 0 or 1).

    Parameters
    ----------
    name, default, doc
        As for :class:`Option`.
    """

    def accepts(self, value) -> bool:
        return isinstance(value, bool)

    @property
    def allowed(self) -> str:
        return "True or False"


@dataclass(frozen=True)
class RelativeTolerance(Real):
    """A :class:`Real` in ``[floor, high)``: below ``floor`` float64 cannot resolve the error asked for.

    A value in ``(low, floor)`` is refused with its own message, naming the
    smallest meaningful value, so that every adaptive method refuses the
    same tolerances before any work (rather than each back end clamping,
    warning or grinding in its own way).

    Parameters
    ----------
    name, default, doc, low, high, closed_high
        As for :class:`Real`.
    floor : float
        The smallest value allowed (default :data:`FLOAT64_RTOL`).
    """

    floor: float = FLOAT64_RTOL

    @property
    def allowed(self) -> str:
        return f"a number in [{self.floor:g}, {self.high:g}{']' if self.closed_high else ')'}"

    def validate(self, value, method: str):
        if super().accepts(value) and value < self.floor:
            raise ValueError(f"option {self.name!r} of method {method!r}: {self.name} = {value:g} is below what "
                             f"float64 can resolve; the smallest meaningful {self.name} is {self.floor:g} "
                             "(about 1000 machine epsilons)")
        return super().validate(value, method)


def tolerances(rtol=1e-6, atol=1e-12) -> tuple[Option, Option]:
    """The ``rtol`` and ``atol`` options of an adaptive method.

    ``rtol`` is a :class:`RelativeTolerance`: below :data:`FLOAT64_RTOL`
    it is refused before any work.
    """
    return (RelativeTolerance("rtol", rtol, "relative tolerance", low=0.0, high=1.0),
            Real("atol", atol, "absolute tolerance", low=0.0, high=1.0))


def max_steps(default: int) -> Option:
    """The step budget of a run: a run that needs more fails with ``SolverError``."""
    return Integer("max_steps", default, "steps allowed over the whole run", minimum=1)


def nonnegative() -> Option:
    """``phi >= -atol`` kept by a conservative correction and a restart of the solver (CVODE).

    The documented way to rely on positivity (docs/integrators.md#invariants):
    where a step ends with ``phi < -atol``, every negative ``phi`` is raised to
    zero by moving volume of the same size from the nearest cells that hold
    some, so that each size's volume and each cell's partition stay what they
    were to round-off, and the solver restarts from the corrected state.
    """
    return Flag("nonnegative", False, "keep phi >= -atol by a conservative correction and a restart")
