"""Exceptions the command line turns into a one-line message and exit code 2 (see docs/io.md)."""
from __future__ import annotations


class InputError(ValueError):
    """A bad input file or option: the message names the file (or option) and the field."""


class OutputError(InputError):
    """An output path that cannot be written, would overwrite an input, or a result that is not finite.

    A subclass of :class:`InputError` so that every ``except InputError`` also catches it.
    """
