"""Chord iterations with a termination test that survives round-off.

diffrax's ``VeryChord`` accepts only after two iterations whose
contraction rate is below 1; when the predictor is already accurate both
corrections are round-off, the rate is noise around 1 and the stage is
declared divergent -- the step is rejected, at tight tolerances often
enough to stall a run.  ``RobustChord`` also accepts as soon as a correction is
below ``kappa`` in the tolerance-scaled norm.  ``LinearChord`` stops
after one iteration: exact when the implicit term is linear and the chord
matrix is its exact iteration matrix (KenCarp4's diffusion, whose
Jacobian is constant, with the same diagonal coefficient in every stage).
"""

from __future__ import annotations

import diffrax
import jax.numpy as jnp
import optimistix as optx


class RobustChord(diffrax.VeryChord):
    """``VeryChord`` that also accepts a correction already below ``kappa``."""

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        at_least_two = state.step >= 2
        rate = state.diffsize / state.diffsize_prev
        factor = state.diffsize * rate / (1 - rate)
        tiny = (state.step >= 1) & (state.diffsize < self.kappa)
        diverged = at_least_two & ~tiny & (~jnp.isfinite(rate) | (rate > 2))
        converged = tiny | (at_least_two & (factor > 0) & (factor < self.kappa))
        linfail = state.result != optx.RESULTS.successful
        result = optx.RESULTS.where(
            linfail, state.result,
            optx.RESULTS.where(diverged, optx.RESULTS.nonlinear_divergence, optx.RESULTS.successful))
        return linfail | converged | diverged, result


class LinearChord(diffrax.VeryChord):
    """One chord iteration: exact for a linear implicit term with its exact matrix."""

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        return state.step >= 1, state.result
