"""The ``pfseg`` console script: signals are answered from the first instruction on.

Importing the command line loads numba, SimpleITK and scikit-image, which
takes a second or two; a Ctrl-C or SIGTERM in that time used to print a
Python traceback (SIGINT) or kill the process with no message (SIGTERM).
Here both end start-up as they end a run: one ``error:`` line, exit 130 / 143.
"""

from __future__ import annotations

import signal
import sys
from typing import NoReturn

INTERRUPTED, TERMINATED = 130, 143


class _StartupTerminated(BaseException):
    """SIGTERM arrived while the command line was still being imported."""


def _raise_terminated(signum, frame):
    raise _StartupTerminated()


def stopped(interrupted: bool) -> NoReturn:
    """End as a signal ends a run: one line on stderr, exit 130 (SIGINT, Ctrl-C) or 143 (SIGTERM)."""
    sys.stderr.write(f"error: {'interrupted' if interrupted else 'terminated'}; no output was written\n")
    sys.exit(INTERRUPTED if interrupted else TERMINATED)


def caused_by(exc: BaseException, kind) -> bool:
    """Whether ``exc`` is, or was raised from, a ``kind``: a signal's exception raised while a class body's
    ``__set_name__`` runs (dataclass fields) comes wrapped in a RuntimeError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def main(argv=None):
    try:
        # kept until cli.main installs its own: restoring the default in between would reopen the gap
        signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread (an embedding program): leave its signals alone
        pass
    try:
        from .cli import main as cli_main

        # cli.main answers signals itself; this also covers the moment before it installs its handler
        cli_main(argv)
    except KeyboardInterrupt:
        stopped(interrupted=True)
    except _StartupTerminated:
        stopped(interrupted=False)
    except Exception as exc:  # a signal during an import, wrapped on the way out
        if caused_by(exc, (KeyboardInterrupt, _StartupTerminated)):
            stopped(interrupted=caused_by(exc, KeyboardInterrupt))
        raise
