"""What a sensitivity engine returns: the state and its tangents at the output times."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Trajectory(NamedTuple):
    """The state and its tangents at the output times, and the run's cost."""

    t: np.ndarray  #: (nt,)
    y: np.ndarray  #: (nt, N)
    s: np.ndarray  #: (P, nt, N): d y / d parameter k
    stats: dict
