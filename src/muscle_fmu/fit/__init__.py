"""Fitting the model to recordings: trials, identification, reports, parameter files and sensitivity."""
