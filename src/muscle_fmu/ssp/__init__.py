"""SSP systems: writing them (write.py) and running them in fmpy and libcosim (masters.py)."""
