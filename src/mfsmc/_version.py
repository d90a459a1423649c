"""mfsmc's version: one place, imported by the package and by the modules that stamp what they write."""

__version__ = "0.1.0"
