"""The multi-rate closed loop, its results and metrics."""
