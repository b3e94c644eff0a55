"""Exceptions the command line turns into a one-line message and exit code 2 (see docs/io.md)."""
from __future__ import annotations


class InputError(ValueError):
    """A bad input file or option: the message names the file (or option) and the field."""


class OutputError(InputError):
    """An output path that cannot be written, would overwrite an input, or a result that is not finite.

    A subclass of :class:`InputError` so that every ``except InputError`` also catches it.
    """


def short_reason(text: str, limit: int = 240) -> str:
    """``text`` on one line, at most ``limit`` characters, cut after a whole sentence (or word) with "…".

    For a library's long message inside ours (torch's "failed finding central directory. This is an
    internal miniz error. If you are seeing this error, there is a high chance ..." becomes its first
    sentence): never cut mid-word or mid-sentence where a sentence fits.
    """
    s = " ".join(str(text).split())
    if len(s) <= limit:
        return s
    head = s[:limit]
    for end in (". ", "; ", ": "):
        cut = head.rfind(end)
        if cut >= limit // 3:
            return head[:cut + (1 if end == ". " else 0)] + " …"
    cut = head.rfind(" ")
    return (head[:cut] if cut >= limit // 3 else head[:limit - 1]) + "…"
