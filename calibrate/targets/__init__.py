"""Calibration targets."""
