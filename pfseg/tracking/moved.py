"""A particle's level set moved by its sampled state, and the clean-up of a moved or mode-tracked one."""

from __future__ import annotations

import numpy as np

from ..levelset import kernels, reinitialise


def moved_without_specks(basis, phi, v, reach, speck_area):
    """``phi`` moved by the basis state ``v``, without the specks the move can leave.

    A normal move with a large displacement can leave islands of a few
    pixels just outside the contour (about half the particles of a frame
    on an occluder sequence); mode tracking then grew some into components
    of their own.  Their pixels are put just across the zero level (the
    evolution's reinitialisation makes them exact).
    """
    moved = basis.apply(phi, v, reach)
    kernels.flip_specks(moved, speck_area)
    return moved


def moved_each(basis, previous, states, reach, speck_area, map_fn) -> list:
    """:func:`moved_without_specks` of ``previous[i]`` by ``states[i]`` for every particle, through ``map_fn``.

    Each slot of ``previous`` is let go once its particle is moved, so a
    level set shared by several particles is freed after the last of them
    (the frame's peak memory held the parents' copies and the moved ones
    at once: 27 MB each for 64 particles on a radius-80 object's window).
    """

    def move(i):
        phi, previous[i] = previous[i], None
        return moved_without_specks(basis, phi, states[i], reach, speck_area)

    return map_fn(move, range(len(previous)))


def drop_unsupported(phi, sampled, reach):
    """``phi`` without the inside components that lie mostly outside the sampled region, reinitialised.

    Mode tracking may grow an island beside the contour (noise, a bright
    neighbour within the band); kept, it drifted towards clutter over the
    following frames and carried the window and the estimate with it.  A
    region that splits keeps both halves: each lies in the sampled region.
    """
    drop, count = kernels.unsupported_components(phi, np.ascontiguousarray(sampled, dtype=np.float64))
    if count == 0:
        return phi
    return reinitialise(np.where(drop, 0.5, phi), reach)
