"""Linear algebra for the implicit integrators: Jacobian structure and colouring, banded
kernels, the per-size preconditioner and the DAE form with the face means as unknowns."""
