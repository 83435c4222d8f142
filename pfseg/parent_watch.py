"""A child process that ends once the process that started it is gone: a batch case's, a compile helper's."""

from __future__ import annotations

import os
import threading
import time

# how often a child checks that its parent is still there, by default
PARENT_POLL_S = 0.5


def exit_with_parent(parent: int, before_exit=None, poll_s: float = PARENT_POLL_S) -> None:
    """End this process (exit status 1) once process ``parent`` is no longer its parent.

    A daemon thread polls every ``poll_s`` seconds; ``before_exit``
    (callable, optional) runs first, e.g. to remove the child's scratch
    folder.  ``parent`` is passed in rather than read here, so a parent gone
    before this call is noticed too.
    """

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        if before_exit is not None:
            before_exit()
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
