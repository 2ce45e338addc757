"""ICM-based singularity-avoiding controller for pseudo-omnidirectional bases."""

__version__ = '0.1.0'
