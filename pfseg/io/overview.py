"""``overview.png``: contours drawn on a montage of frames, readable at a glance."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..levelset import mask_polygons


def pick_frames(n_frames: int, n_show: int, keys=()) -> list:
    """Evenly spaced frame indices, always including the key frames when there is room."""
    if n_frames <= n_show:
        return list(range(n_frames))
    picks = set(sorted(keys)[:n_show])
    for t in np.linspace(0, n_frames - 1, n_show).round().astype(int):
        if len(picks) >= n_show:
            break
        picks.add(int(t))
    return sorted(picks)


def crop_window(masks, shape, margin=0.6, min_size=48):
    """Rows/columns around every mask, grown by ``margin`` of its size, so a small object is visible."""
    any_mask = np.asarray(masks).any(axis=0)
    if not any_mask.any():
        return slice(0, shape[0]), slice(0, shape[1])
    rows, cols = np.nonzero(any_mask)
    out = []
    for lo, hi, n in ((rows.min(), rows.max(), shape[0]), (cols.min(), cols.max(), shape[1])):
        half = max((hi - lo + 1) * (0.5 + margin), min_size / 2)
        centre = 0.5 * (lo + hi)
        a, b = int(max(0, np.floor(centre - half))), int(min(n, np.ceil(centre + half) + 1))
        out.append(slice(a, b))
    return tuple(out)


def draw_outlines(ax, mask, colour, width):
    """The outlines of ``mask``'s regions drawn on ``ax`` (an image of the same rows and columns)."""
    for p in mask_polygons(mask):
        closed = np.vstack([p, p[:1]])
        ax.plot(closed[:, 1], closed[:, 0], color=colour, linewidth=width)


# room above each picture for its title, and above the montage for the montage's, in inches
TITLE_INCHES = 0.32
SUPTITLE_INCHES = 0.35
# share of a row kept below the montage for the objects' legend
LEGEND_SHARE = 0.12


def write_overview(path: Path, frames, masks, keys=(), n_show=12, title="", labels=None, objects=None):
    """Montage of up to ``n_show`` frames with the mask outlines in colour (key frames in yellow).

    ``objects``: several objects' outlines instead, as [(name, rgb, (T, M, N) bool)], each in its colour.
    """
    import matplotlib.pyplot as plt

    fig = overview_figure(frames, masks, keys, n_show, title, labels, objects)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def overview_figure(frames, masks, keys=(), n_show=12, title="", labels=None, objects=None):
    """The figure of :func:`write_overview` (for the caller to save and close)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = pick_frames(len(frames), n_show, keys)
    rows_sl, cols_sl = crop_window(masks, frames.shape[1:])
    # only the frames shown are read (a long sequence's frames are made one at a time)
    pictures = {t: np.asarray(frames[t])[rows_sl, cols_sl] for t in shown}
    masks = np.asarray(masks)[:, rows_sl, cols_sl]
    cols = min(len(shown), 4 if len(shown) <= 8 else 6)
    rows = int(np.ceil(len(shown) / cols))
    h, w = masks.shape[1:]
    size = 2.6
    # a wide picture is short: each row gets its title's height on top, or the titles of the second row
    # hid under the first row's pictures (a 24-frame 16:9 video)
    height = rows * (size * h / w + TITLE_INCHES) + (SUPTITLE_INCHES if title else 0.1)
    fig, axes = plt.subplots(rows, cols, figsize=(cols * size, height), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, t in zip(axes.ravel(), shown):
        ax.imshow(pictures[t], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        if objects is None:
            draw_outlines(ax, masks[t], "yellow" if t in keys else "red", 1.2)
        for _, rgb, object_masks in objects or ():
            draw_outlines(ax, np.asarray(object_masks[t])[rows_sl, cols_sl], rgb, 1.2)
        text = f"{t}" + (" key" if t in keys else "")
        if labels is not None:
            text += f"  {labels[t]}"
        ax.set_title(text, fontsize=8)
    if objects:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=rgb, linewidth=2, label=name) for name, rgb, _ in objects]
        fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, LEGEND_SHARE / rows if objects else 0, 1, 1))
    return fig
