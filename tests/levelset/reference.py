"""Plain-NumPy references of the numba kernels, written for clarity, not speed."""

from __future__ import annotations

import numpy as np


def rho(s, kind, scale):
    s = np.asarray(s, dtype=float)
    if kind == "squared":
        return s**2
    if kind == "lorentzian":
        return np.log1p(s**2 / (2 * scale**2))
    if kind == "leclerc":
        return 1 - np.exp(-(s**2) / scale**2)
    return np.minimum(s**2, scale**2)


def segment_distances(points, a, b):
    """(P,) distances from points (P, 2) to segment a-b."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(ab @ ab, 1e-300), 0, 1) if ab @ ab > 0 else np.zeros(len(points))
    proj = a + t[:, None] * ab
    return np.linalg.norm(points - proj, axis=1)


def polygon_sdf(polygons, shape):
    grid = np.stack(np.mgrid[: shape[0], : shape[1]], -1).reshape(-1, 2).astype(float)
    best = np.full(len(grid), np.inf)
    inside = np.zeros(len(grid), bool)
    for poly in polygons:
        poly = np.asarray(poly, float)
        for a, b in zip(poly, np.roll(poly, -1, axis=0)):
            best = np.minimum(best, segment_distances(grid, a, b))
            crosses = (a[0] > grid[:, 0]) != (b[0] > grid[:, 0])
            with np.errstate(divide="ignore", invalid="ignore"):
                col = a[1] + (grid[:, 0] - a[0]) * (b[1] - a[1]) / (b[0] - a[0])
            inside ^= crosses & (grid[:, 1] < col)
    return np.where(inside, -best, best).reshape(shape)


def band_distance(segments, shape, width):
    grid = np.stack(np.mgrid[: shape[0], : shape[1]], -1).reshape(-1, 2).astype(float)
    best = np.full(len(grid), float(width))
    for r0, c0, r1, c1 in segments:
        best = np.minimum(best, segment_distances(grid, np.array([r0, c0]), np.array([r1, c1])))
    return best.reshape(shape)


def _shift(a, dr, dc):
    """a[i + dr, j + dc] with the border replicated."""
    m, n = a.shape
    r = np.clip(np.arange(m) + dr, 0, m - 1)
    c = np.clip(np.arange(n) + dc, 0, n - 1)
    return a[np.ix_(r, c)]


def speed(
    phi,
    image,
    g,
    g_r,
    g_c,
    c_in,
    c_out,
    kind,
    scale,
    norm,
    w_region,
    w_edge,
    mu,
    balloon,
    anchor=None,
    anchor_weight=0.0,
    hold=None,
):
    """Dense d phi / dt of the same scheme as kernels.band_speed (only the pull where ``hold``)."""
    pr = 0.5 * (_shift(phi, 1, 0) - _shift(phi, -1, 0))
    pc = 0.5 * (_shift(phi, 0, 1) - _shift(phi, 0, -1))
    prr = _shift(phi, 1, 0) - 2 * phi + _shift(phi, -1, 0)
    pcc = _shift(phi, 0, 1) - 2 * phi + _shift(phi, 0, -1)
    prc = 0.25 * (_shift(phi, 1, 1) - _shift(phi, 1, -1) - _shift(phi, -1, 1) + _shift(phi, -1, -1))
    g2 = pr**2 + pc**2
    kappa = np.clip((prr * pc**2 - 2 * pr * pc * prc + pcc * pr**2) / (g2 + 1e-10) ** 1.5, -1, 1)
    force = mu * kappa
    if w_region > 0:
        force = force + w_region * np.clip(
            (rho(image - c_in, kind, scale) - rho(image - c_out, kind, scale)) / norm, -1, 1
        )
    advect = 0.0
    if w_edge > 0:
        force = force + w_edge * g * (kappa - balloon)
        advect = w_edge * (g_r * pr + g_c * pc)
    out = force * np.sqrt(g2) + advect
    if hold is not None:
        out = np.where(hold, 0.0, out)
    if anchor_weight > 0:
        out = out - anchor_weight * (phi - anchor)
    return out


def region_energy(image, phi, c_in, c_out, kind, scale, band):
    near = np.abs(phi) < band
    inside = phi < 0
    return float(
        rho(image - c_in, kind, scale)[near & inside].sum() + rho(image - c_out, kind, scale)[near & ~inside].sum()
    )


def band_distance_values(segments, values, shape, width):
    grid = np.stack(np.mgrid[: shape[0], : shape[1]], -1).reshape(-1, 2).astype(float)
    best = np.full(len(grid), float(width))
    val = np.zeros(len(grid))
    for (r0, c0, r1, c1), (v0, v1) in zip(segments, values):
        a, b = np.array([r0, c0]), np.array([r1, c1])
        ab = b - a
        t = np.clip(((grid - a) @ ab) / (ab @ ab), 0, 1) if ab @ ab > 0 else np.zeros(len(grid))
        d = np.linalg.norm(grid - (a + t[:, None] * ab), axis=1)
        closer = d < best
        best[closer] = d[closer]
        val[closer] = ((1 - t) * v0 + t * v1)[closer]
    return best.reshape(shape), val.reshape(shape)


def warp_affine(phi, matrix, offset, clamp):
    from scipy import ndimage

    m, n = phi.shape
    rr, cc = np.mgrid[:m, :n].astype(float)
    r = np.clip(matrix[0][0] * rr + matrix[0][1] * cc + offset[0], 0, m - 1)
    c = np.clip(matrix[1][0] * rr + matrix[1][1] * cc + offset[1], 0, n - 1)
    return np.clip(ndimage.map_coordinates(phi, [r, c], order=1, mode="nearest"), -clamp, clamp)


def window_energy(image, phi, c_in, c_out, kind, scale, window):
    r0, r1, c0, c1 = window
    img, p = image[r0:r1, c0:c1], phi[r0:r1, c0:c1]
    return float(np.where(p < 0, rho(img - c_in, kind, scale), rho(img - c_out, kind, scale)).sum())


def zero_segments(phi, level):
    """Marching squares cell by cell; saddles pair the corners the centre value agrees with."""
    out = []
    m, n = phi.shape
    for i in range(m - 1):
        for j in range(n - 1):
            corners = {"ul": (i, j), "ur": (i, j + 1), "lr": (i + 1, j + 1), "ll": (i + 1, j)}
            high = {k: phi[p] >= level for k, p in corners.items()}

            def cross(a, b, corners=corners):
                pa, pb = np.array(corners[a], float), np.array(corners[b], float)
                t = (level - phi[corners[a]]) / (phi[corners[b]] - phi[corners[a]])
                return tuple(pa + t * (pb - pa))

            edges = {"top": ("ul", "ur"), "right": ("ur", "lr"), "bottom": ("ll", "lr"), "left": ("ul", "ll")}
            crossed = [e for e, (a, b) in edges.items() if high[a] != high[b]]
            if len(crossed) == 2:
                out.append(cross(*edges[crossed[0]]) + cross(*edges[crossed[1]]))
            elif len(crossed) == 4:
                centre_high = np.mean([phi[p] for p in corners.values()]) >= level
                # when the centre agrees with ul, ul's diagonal pair is joined: cut off ur and ll
                if centre_high == high["ul"]:
                    pairs = (("top", "right"), ("left", "bottom"))
                else:
                    pairs = (("top", "left"), ("right", "bottom"))
                for a, b in pairs:
                    out.append(cross(*edges[a]) + cross(*edges[b]))
    return np.array(out).reshape(-1, 4)


def contour_parametrisation(phi, reach):
    """Components of the padded zero level, longest first, from their top-most vertex, and arclength params."""
    from skimage import measure

    padded = np.pad(phi, 1, constant_values=reach)
    comps = [c - 1.0 for c in measure.find_contours(padded, 0.0) if len(c) >= 3]
    comps.sort(key=lambda c: -np.hypot(*np.diff(c, axis=0).T).sum())
    segments, params, start = [], [], 0.0
    for c in comps:
        closed = c[:-1] if np.allclose(c[0], c[-1]) else c
        top = int(np.lexsort((closed[:, 1], closed[:, 0]))[0])
        ring = np.vstack([np.roll(closed, -top, axis=0), np.roll(closed, -top, axis=0)[:1]])
        seg_len = np.hypot(*np.diff(ring, axis=0).T)
        cum = start + np.concatenate([[0.0], np.cumsum(seg_len)])
        segments.append(np.hstack([ring[:-1], ring[1:]]))
        params.append(np.column_stack([cum[:-1], cum[1:]]))
        start = cum[-1]
    if not segments:
        return np.empty((0, 4)), np.empty((0, 2))
    return np.vstack(segments), np.vstack(params) / max(start, 1e-12)


def speck_pixels(phi, min_area):
    """Pixels of the inside components and holes below min_area (scipy's 4-connected labels)."""
    from scipy import ndimage

    inside = phi < 0
    flip = np.zeros(phi.shape, dtype=bool)
    for region in (inside, ~inside):
        labels, n = ndimage.label(region)
        if n <= 1:
            continue
        sizes = np.bincount(labels.ravel())
        small = np.flatnonzero(sizes < min_area)
        flip |= np.isin(labels, small[small > 0])
    return flip


def length_and_edge(phi, g):
    from scipy import ndimage

    segs = zero_segments(phi, 0.0)
    seg = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    mid = 0.5 * (segs[:, :2] + segs[:, 2:])
    return seg.sum(), float(np.dot(ndimage.map_coordinates(g, mid.T, order=1, mode="nearest"), seg))


def _neighbours4(p, shape):
    i, j = p
    for q in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
        if 0 <= q[0] < shape[0] and 0 <= q[1] < shape[1]:
            yield q


def _from_inner(phi, label, p, inner, side):
    """Unit step from the neighbours labelled ``inner``: nearest to the zero level, or None without one."""
    values = [phi[q] + side for q in _neighbours4(p, phi.shape) if label[q] == inner]
    if not values:
        return None
    return min(values) if side > 0 else max(values)


def _points(label, value):
    return [tuple(p) for p in np.argwhere(label == value)]


def sparse_layers(phi):
    """Whitaker's layers of a signed distance, as (phi with unit-step layer values, labels in -3..3)."""
    phi = np.array(phi, dtype=float)
    label = np.where(phi > 0, 3, -3)
    label[np.abs(phi) <= 0.5] = 0
    m, n = phi.shape
    for i in range(m):  # opposite-sign neighbours with no zero point between (not a distance): the nearer joins
        for j in range(n):
            for q in ((i, j - 1), (i - 1, j)):
                if label[i, j] == 0 or q[0] < 0 or q[1] < 0 or label[q] != -label[i, j]:
                    continue
                nearer = (i, j) if abs(phi[i, j]) < abs(phi[q]) else q
                phi[nearer], label[nearer] = np.clip(phi[nearer], -0.5, 0.5), 0
    for layer in (1, 2):
        for side in (-1, 1):
            new = {
                q
                for p in _points(label, side * (layer - 1))
                for q in _neighbours4(p, phi.shape)
                if label[q] == 3 * side and (phi[q] > 0) == (side > 0)
            }
            for q in new:
                label[q] = side * layer
            for q in new:
                phi[q] = _from_inner(phi, label, q, side * (layer - 1), side)
    return phi, label


def sparse_steps(phi, speed_of, iterations, dt, max_change=0.5):
    """Sparse-field steps with sets and labels: ``speed_of(phi)`` is the dense speed, read on the zero layer.

    Written from Whitaker (1998) step by step, independently of the kernel:
    the zero layer moves; layers +-1 take unit steps from it and +-2 from
    +-1, points out of their range change layer (labels change only after
    every point is judged); new +-1 points bring their far neighbours into
    +-2.  Returns (phi, labels).
    """
    phi, label = sparse_layers(phi)
    for _ in range(iterations):
        zero = _points(label, 0)
        if not zero:
            break
        v = speed_of(phi)
        moved = {k: set() for k in (-2, -1, 0, 1, 2)}
        for p in zero:
            phi[p] += np.clip(dt * v[p], -max_change, max_change)
            if phi[p] > 0.5:
                moved[1].add(p)
            elif phi[p] < -0.5:
                moved[-1].add(p)
        for layer in (1, 2):
            for side in (-1, 1):
                for p in _points(label, side * layer):
                    value = _from_inner(phi, label, p, side * (layer - 1), side)
                    if value is not None:
                        phi[p] = value
                    s = np.inf if value is None else side * value
                    if s <= layer - 0.5:
                        moved[side * (layer - 1)].add(p)
                    elif s > layer + 0.5 and layer == 1:
                        moved[2 * side].add(p)
                    elif s > layer + 0.5:
                        label[p], phi[p] = 3 * side, 3.0 * side
        for layer in (0, -1, 1, -2, 2):
            for p in moved[layer]:
                label[p] = layer
            if abs(layer) == 1:
                new = {q for p in moved[layer] for q in _neighbours4(p, phi.shape) if label[q] == 3 * layer}
                for q in new:
                    label[q] = 2 * layer
                for q in new:
                    phi[q] = _from_inner(phi, label, q, layer, layer)
                moved[2 * layer] |= new
    return phi, label
