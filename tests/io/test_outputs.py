"""What sysid reads as masks: a track output's masks/ or a folder of mask images, and nothing else."""

import json

import numpy as np
import pytest
from skimage import io as skio

from pfseg.errors import PfsegError
from pfseg.io.outputs import MAX_MASK_VALUES, read_mask_folder


def _write(folder, frames):
    folder.mkdir(parents=True, exist_ok=True)
    for t, f in enumerate(frames):
        skio.imsave(folder / f"{t}.png", f.astype(np.uint8), check_contrast=False)
    return folder


def test_grey_images_and_full_masks_are_refused_and_labels_are_read(tmp_path):
    disks = np.zeros((4, 20, 20), np.uint8)
    disks[:, 5:12, 6:14] = 255
    masks, described = read_mask_folder(_write(tmp_path / "m", disks))
    assert masks.dtype == bool and masks.sum() == disks.astype(bool).sum() and described["kind"] == "mask folder"
    labels = disks // 255
    labels[:, 0, :20] = np.arange(1, 21)  # 20 objects a frame, as pfseg's own labelled masks/ can hold
    read = read_mask_folder(_write(tmp_path / "l", labels))[0]
    assert len(np.unique(labels[0])) == 21 and np.array_equal(read, labels > 0)
    grey = np.random.default_rng(0).integers(0, 256, (4, 20, 20))
    assert len(np.unique(grey[0])) > MAX_MASK_VALUES
    with pytest.raises(PfsegError, match=r"frame 0 holds \d+ grey levels: an image, not a mask"):
        read_mask_folder(_write(tmp_path / "g", grey))
    with pytest.raises(PfsegError, match="frame 0's mask fills the whole image"):
        read_mask_folder(_write(tmp_path / "f", np.full((4, 20, 20), 255)))


def test_a_report_without_its_masks_is_not_read_as_a_mask_folder(tmp_path):
    _write(tmp_path / "t", np.zeros((4, 20, 20)))  # images beside the report, as overview.png would be
    (tmp_path / "t" / "report.json").write_text(json.dumps({"command": "track"}), encoding="utf-8")
    with pytest.raises(PfsegError, match="has a report.json but no masks/ folder"):
        read_mask_folder(tmp_path / "t")
