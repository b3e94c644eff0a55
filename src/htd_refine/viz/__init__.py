"""Plots: per-joint speed and acceleration over time (the right panel of the paper's Fig. 3)."""
from .plots import plot_dynamics

__all__ = ["plot_dynamics"]
