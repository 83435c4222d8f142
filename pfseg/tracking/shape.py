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
# fitted_to_seen: at least this share of the region must be seen; fixed-point steps and their tolerance (pixels)
MIN_SEEN_SHARE = 0.15
FIT_STEPS = 4
FIT_TOLERANCE = 0.25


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

    def pose(self, region, previous_rotation=0.0, prior_area=None, prior_share=0.0):
        """(A, centre, rotation): x_current = A (x_key - c_key) + centre; None for an empty region.

        ``region`` is a mask or a level set (negative inside).  With
        ``prior_area``, the pose's area is the geometric mean of the region's
        and ``prior_area``, weighted ``1 - prior_share`` and ``prior_share``:
        the share of the contour the image says nothing about (an occluder)
        keeps the size it had rather than the size of what is still seen.
        """
        m = moments(region)
        if m is None:
            return None
        area, centre, cov = m
        target = area
        if prior_area is not None and prior_share > 0 and prior_area > 0:
            target = float(np.exp((1.0 - prior_share) * np.log(area) + prior_share * np.log(prior_area)))
        vals, vecs = _axes(cov)
        oriented = self.oriented and vals[0] > MIN_ANISOTROPY**2 * vals[1]
        if oriented:
            key_angle = np.arctan2(self.vecs[1, 0], self.vecs[0, 0])
            cur_angle = np.arctan2(vecs[1, 0], vecs[0, 0])
            candidates = [_wrap(cur_angle - key_angle + k * np.pi) for k in (0, 1)]
            rotation = min(candidates, key=lambda a: abs(_wrap(a - previous_rotation)))
            R = _rotation(rotation)
            stretch = np.diag(np.sqrt(vals / self.vals))
            A = R @ self.vecs @ stretch @ self.vecs.T * np.sqrt(target / area)
        else:
            rotation = previous_rotation
            A = np.sqrt(target / self.area) * _rotation(rotation)
        return A, centre, rotation

    def carried(self, region, previous_rotation=0.0, window=None, prior_area=None, prior_share=0.0):
        """The key shape's level set at the pose of ``region``, and the rotation used; (None, rotation) if empty.

        ``region`` (a mask or a level set) and the result are on ``window`` (a
        :class:`~pfseg.tracking.window.Window` of the key frame's grid; default the whole grid);
        ``prior_area`` and ``prior_share`` as in :meth:`pose`.
        """
        pose = self.pose(region, previous_rotation, prior_area, prior_share)
        if pose is None:
            return None, previous_rotation
        A, centre, rotation = pose
        origin = np.zeros(2) if window is None else window.origin
        return self.at_pose(A, centre + origin, origin, np.shape(region)), rotation

    def fitted_to_seen(self, region, hold, previous_rotation=0.0, window=None, prior_area=None, prior_share=0.0):
        """The key shape at the pose of ``region``, shifted so that its seen part lies where the region's does.

        ``hold`` marks the pixels without evidence (an occluder).  The pose
        of a partly hidden region is biased towards what is still seen;
        this shifts the carried shape until the centroid of its part outside
        ``hold`` is that of the region's part outside ``hold`` (a few
        fixed-point steps), so the hidden part is where the seen part says
        the object is.  Returns the level set on ``window`` (as
        :meth:`carried`), or None when the region is empty or too little of
        it is seen (below ``MIN_SEEN_SHARE`` of its pixels).
        """
        pose = self.pose(region, previous_rotation, prior_area, prior_share)
        if pose is None:
            return None
        A, centre, _ = pose
        seen = np.asarray(hold) == 0
        inside = as_level_set(region) < 0
        visible = inside & seen
        if visible.sum() < MIN_SEEN_SHARE * inside.sum():
            return None
        target = np.argwhere(visible).mean(axis=0)
        origin = np.zeros(2) if window is None else np.asarray(window.origin, float)
        shift = np.zeros(2)
        for _ in range(FIT_STEPS):
            phi = self.at_pose(A, centre + shift + origin, origin, np.shape(region))
            part = (phi < 0) & seen
            if not part.any():
                return None
            step = target - np.argwhere(part).mean(axis=0)
            shift += step
            if np.hypot(*step) < FIT_TOLERANCE:
                break
        return self.at_pose(A, centre + shift + origin, origin, np.shape(region))

    def at_pose(self, A, centre, origin=(0.0, 0.0), shape=None):
        """The key shape's level set mapped by x -> A (x - c_key) + centre, on the grid of ``shape`` at ``origin``."""
        Ainv = np.linalg.inv(A)
        shape = self.phi.shape if shape is None else shape
        # out[x] = key(Ainv (x + origin - centre) + c_key)
        offset = self.centre + Ainv @ (np.asarray(origin, float) - centre)
        # distances scale with the map; sqrt(det A) keeps them close to pixels
        moved = kernels.warp_affine(
            self.phi,
            Ainv[0, 0],
            Ainv[0, 1],
            Ainv[1, 0],
            Ainv[1, 1],
            offset[0],
            offset[1],
            self.reach,
            int(shape[0]),
            int(shape[1]),
        )
        moved *= np.sqrt(abs(np.linalg.det(A)))  # in place: a second window-sized array per particle held the GIL
        return moved
