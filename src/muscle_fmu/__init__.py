"""muscle-fmu: a skeletal-muscle contraction model as an FMI 2.0 FMU."""

__version__ = "0.1.0"
