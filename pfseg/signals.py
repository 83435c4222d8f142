"""Ctrl-C and SIGTERM: one exception, one handler, one way to end (one ``error:`` line, exit 130 / 143).

The console script (:mod:`pfseg.entry`) installs the handler before it
imports the command line; the command line (:func:`pfseg.cli.main`) keeps it
while a command loads numba, SimpleITK and scikit-image and runs. A SIGTERM then unwinds like Ctrl-C, so temporary outputs are removed on
the way out.
"""

from __future__ import annotations

import signal
import sys
from typing import NoReturn

INTERRUPTED, TERMINATED = 130, 143


class Terminated(BaseException):
    """SIGTERM arrived: unwind like Ctrl-C."""


def _raise_terminated(signum, frame):
    raise Terminated()


def on_sigterm_raise():
    """Make SIGTERM raise :class:`Terminated`; the previous handler, or None off the main thread (left alone)."""
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread (an embedding program): leave its signals alone
        return None


def restore(previous) -> None:
    """Put back the handler :func:`on_sigterm_raise` returned (nothing for None)."""
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def stopped(interrupted: bool) -> NoReturn:
    """End as a signal ends a run: one line on stderr, exit 130 (SIGINT, Ctrl-C) or 143 (SIGTERM)."""
    sys.stderr.write(f"error: {'interrupted' if interrupted else 'terminated'}; no output was written\n")
    sys.exit(INTERRUPTED if interrupted else TERMINATED)


def caused_by(exc: BaseException | None, kind) -> bool:
    """Whether ``exc`` is, or was raised from, a ``kind``: a signal's exception raised while a class body's
    ``__set_name__`` runs (dataclass fields) comes wrapped in a RuntimeError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def signalled(exc: BaseException | None) -> bool:
    """Whether ``exc`` is, or was raised from, Ctrl-C or SIGTERM."""
    return caused_by(exc, (KeyboardInterrupt, Terminated))
