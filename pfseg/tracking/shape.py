"""Shape memory: the key frame's shape carried to a particle's current pose.

The pose is the affine map that takes the key region's first and second
moments (centroid, covariance) to the current region's: translation, an
anisotropic stretch along the principal axes, and the rotation between the
principal axes (chosen closest to the particle's previous rotation, since
moments fix axes only up to a half turn).  Aligning by the centroid alone
would pull a contour that really changes shape or viewpoint back to the
key shape; aligning by the affine pose keeps that change and removes only
what no affine map explains (a look-alike glued on, an occluded part lost).
"""

from __future__ import annotations

import numpy as np

from ..levelset import kernels

# principal axes are only trusted when the region is this much longer than wide
MIN_ANISOTROPY = 1.15


def as_level_set(region):
    """A float64 array negative on the region: a level set as it is, a boolean mask as -1/+1."""
    region = np.asarray(region)
    if region.dtype == bool:
        return np.where(region, -1.0, 1.0)
    return np.ascontiguousarray(region, dtype=np.float64)


def moments(region):
    """Area, centroid (2,) and covariance (2, 2) of a region (a mask, or a level set's negative part).

    None when the region has fewer than 3 pixels.
    """
    n, sr, sc, srr, src, scc = kernels.region_moments(as_level_set(region))
    if n < 3:
        return None
    centre = np.array([sr, sc]) / n
    second = np.array([[srr, src], [src, scc]]) - n * np.outer(centre, centre)
    cov = second / (n - 1) + np.eye(2) / 12.0  # + pixel extent, so thin regions stay invertible
    return int(n), centre, cov


def _axes(cov):
    vals, vecs = np.linalg.eigh(cov)
    order = np.argsort(vals)[::-1]
    return vals[order], vecs[:, order]


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


class ShapeMemory:
    """The key region's signed distance and moments, and the pose that carries them to a particle."""

    def __init__(self, key_phi, key_mask, reach):
        self.phi = np.ascontiguousarray(key_phi, dtype=np.float64)
        self.reach = float(reach)
        m = moments(key_mask)
        if m is None:
            raise ValueError("the key region is empty")
        self.area, self.centre, cov = m
        self.vals, self.vecs = _axes(cov)
        self.oriented = self.vals[0] > MIN_ANISOTROPY**2 * self.vals[1]

    def pose(self, region, previous_rotation=0.0):
        """(A, centre, rotation): x_current = A (x_key - c_key) + centre; None for an empty region.

        ``region`` is a mask or a level set (negative inside).
        """
        m = moments(region)
        if m is None:
            return None
        area, centre, cov = m
        vals, vecs = _axes(cov)
        oriented = self.oriented and vals[0] > MIN_ANISOTROPY**2 * vals[1]
        if oriented:
            key_angle = np.arctan2(self.vecs[1, 0], self.vecs[0, 0])
            cur_angle = np.arctan2(vecs[1, 0], vecs[0, 0])
            candidates = [_wrap(cur_angle - key_angle + k * np.pi) for k in (0, 1)]
            rotation = min(candidates, key=lambda a: abs(_wrap(a - previous_rotation)))
            R = _rotation(rotation)
            stretch = np.diag(np.sqrt(vals / self.vals))
            A = R @ self.vecs @ stretch @ self.vecs.T
        else:
            rotation = previous_rotation
            A = np.sqrt(area / self.area) * _rotation(rotation)
        return A, centre, rotation

    def carried(self, region, previous_rotation=0.0, window=None):
        """The key shape's level set at the pose of ``region``, and the rotation used; (None, rotation) if empty.

        ``region`` (a mask or a level set) and the result are on ``window`` (a
        :class:`~pfseg.tracking.window.Window` of the key frame's grid; default the whole grid).
        """
        pose = self.pose(region, previous_rotation)
        if pose is None:
            return None, previous_rotation
        A, centre, rotation = pose
        origin = np.zeros(2) if window is None else window.origin
        return self.at_pose(A, centre + origin, origin, np.shape(region)), rotation

    def at_pose(self, A, centre, origin=(0.0, 0.0), shape=None):
        """The key shape's level set mapped by x -> A (x - c_key) + centre, on the grid of ``shape`` at ``origin``."""
        Ainv = np.linalg.inv(A)
        shape = self.phi.shape if shape is None else shape
        # out[x] = key(Ainv (x + origin - centre) + c_key)
        offset = self.centre + Ainv @ (np.asarray(origin, float) - centre)
        # distances scale with the map; sqrt(det A) keeps them close to pixels
        moved = kernels.warp_affine(self.phi, Ainv[0, 0], Ainv[0, 1], Ainv[1, 0], Ainv[1, 1], offset[0], offset[1],
                                    self.reach, int(shape[0]), int(shape[1]))
        return moved * np.sqrt(abs(np.linalg.det(A)))
