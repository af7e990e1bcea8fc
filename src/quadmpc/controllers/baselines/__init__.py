"""Baseline controllers flown on the same interface as the paper's cascade."""

from .lqr import LqrSettings, LqrTracker
from .se3 import Se3Settings, Se3Tracker

__all__ = ["LqrSettings", "LqrTracker", "Se3Settings", "Se3Tracker"]
