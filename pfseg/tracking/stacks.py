"""The particles' level-set stacks, one per step, taken from buffers that no live array uses any more.

Each filter step writes its particles' tracked level sets into one
(N, M, N') stack, which the estimate reads at once and the next step's
cloud holds as views.  A new stack each step is new memory: its pages fault
on first write, and NumPy asks for huge pages for arrays of 4 MB and more,
which this machine's kernel compacts memory for on the fault.  Measured on
512 x 512 blobs with one worker thread (``tracker.workers: 1``; a one-off
script timing the copy of each particle into the stack, commit 9b5b7d5):
0.19 ms per particle for a radius-40 object and 1.48 ms for radius 120
(9 % of a particle's time) into a new stack, 0.01 and 0.07 ms into a
reused one.

A buffer is free when nothing but the pool refers to it: every stack and
every particle's level set taken from it is a NumPy view whose ``base`` is
the buffer, so its reference count says whether a state still uses it
(while a step fills its stack, the state it started from holds the last
one).  A stack is always written in full before it is read.
"""

from __future__ import annotations

import sys

import numpy as np

# a buffer is made this much larger than the stack asked for: the window follows the object, a few pixels a
# frame, and a buffer that fits the next frames is not made again
HEADROOM = 1.15
# references to a free buffer: the pool's list and getrefcount's own argument
_FREE_REFS = 2


class StackPool:
    """Buffers for the steps' (N, M, N') float64 stacks, reused once no array refers to them."""

    def __init__(self):
        self._buffers: list[np.ndarray] = []

    def take(self, shape: tuple) -> np.ndarray:
        """A C-contiguous float64 array of ``shape``, its values undefined: a view of a free buffer or of a new one."""
        size = int(np.prod(shape))
        free = [k for k in range(len(self._buffers)) if self._is_free(k)]
        fits = [k for k in free if self._buffers[k].size >= size]
        if fits:
            buf = self._buffers[min(fits, key=lambda k: self._buffers[k].size)]
        else:
            # a free buffer too small for this step is let go: the pool holds no more buffers than live stacks
            # plus the one being filled
            self._buffers = [self._buffers[k] for k in range(len(self._buffers)) if k not in free]
            buf = np.empty(int(size * HEADROOM))
            self._buffers.append(buf)
        return buf[:size].reshape(shape)

    def _is_free(self, k: int) -> bool:
        # indexed, not a loop variable: a name bound to the buffer would be one more reference
        return sys.getrefcount(self._buffers[k]) <= _FREE_REFS

    def __len__(self) -> int:
        return len(self._buffers)

    def clear(self):
        """Let every buffer go (arrays still using one keep it alive)."""
        self._buffers = []
