"""The ``knotplan`` command line: a thin layer that parses, calls the library and renders."""

from knotplan.cli.app import main

__all__ = ["main"]
