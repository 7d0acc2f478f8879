"""Figures: maps now; runs and reports as the simulator and evaluation grow."""
