"""Children that a test interrupts start with Ctrl-C's default action.

A shell without job control starts a background job (``cmd &``, ``nohup``) with SIGINT ignored, and an ignored
signal stays ignored across ``exec``: Python then installs no KeyboardInterrupt handler, and the batch driver keeps
it ignored on purpose (``batch/run.py``: "nohup, a background job"). A test that sends SIGINT to a child would then
test how the suite was launched, not the code; the child gets the default disposition here, as a terminal's
foreground job has it.
"""
from __future__ import annotations

import signal


def sigint_default() -> None:
    """``preexec_fn`` for :class:`subprocess.Popen`: SIGINT back to its default before the child's ``exec``."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
