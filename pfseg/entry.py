"""The ``pfseg`` console script: signals are answered from the first instruction on.

A command loads numba, SimpleITK and scikit-image when it starts (the
command line itself imports none of them), which takes a second or two; a
Ctrl-C or SIGTERM in that time used to print a Python traceback (SIGINT) or
kill the process with no message (SIGTERM).
Here both end start-up as they end a run (:mod:`pfseg.signals`): one
``error:`` line, exit 130 / 143.
"""

from __future__ import annotations

from .signals import Terminated, caused_by, on_sigterm_raise, signalled, stopped


def main(argv=None):
    # kept until cli.main installs the same handler: restoring the default in between would reopen the gap
    on_sigterm_raise()
    try:
        from .cli import main as cli_main

        # cli.main answers signals itself; this also covers the moment before it installs its handler
        cli_main(argv)
    except KeyboardInterrupt:
        stopped(interrupted=True)
    except Terminated:
        stopped(interrupted=False)
    except Exception as exc:  # a signal during an import, wrapped on the way out
        if signalled(exc):
            stopped(interrupted=caused_by(exc, KeyboardInterrupt))
        raise
