"""Files: atomic writes, netCDF, figures and progress reporting."""
