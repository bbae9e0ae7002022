"""vehicle-stack: grade-map localization and energy-optimal control on a real CAN bus."""

__version__ = "0.1.0"
