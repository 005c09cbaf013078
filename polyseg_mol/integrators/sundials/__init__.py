"""SUNDIALS CVODE and IDA (scikit-sundae) on the one RHS."""
