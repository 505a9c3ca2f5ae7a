"""Sketch to motion: the strokes file, motion recognition ($1 / Protractor) and the motion templates."""
