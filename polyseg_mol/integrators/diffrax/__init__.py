"""diffrax (JAX) solvers on the one RHS, compiled into one program per model skeleton."""
