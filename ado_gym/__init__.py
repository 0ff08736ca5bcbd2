"""ado-gym: a Gymnasium benchmark for model selection in model predictive control."""

__version__ = "0.1.0"
