"""Desired trajectories x_d(t) with their exact derivatives to any order."""

from mfsmc.references.reference import FunctionReference, Polynomial, Reference, Sine, SmoothStep

__all__ = ["FunctionReference", "Polynomial", "Reference", "Sine", "SmoothStep"]
