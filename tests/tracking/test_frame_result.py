"""A frame's result keeps its mask and probability map as the box around the object."""

import numpy as np
import pytest

from pfseg.tracking.frame_result import FrameResult, Patch


@pytest.mark.parametrize("box", [(2, 5, 3, 7), (0, 10, 0, 12), None])
def test_a_patch_gives_back_the_full_array(box):
    full = np.zeros((10, 12), np.uint8)
    if box is not None:
        r0, r1, c0, c1 = box
        full[r0:r1, c0:c1] = np.arange((r1 - r0) * (c1 - c0)).reshape(r1 - r0, c1 - c0) % 7 + 1
    patch = Patch.of(full)
    assert np.array_equal(patch.full(), full) and patch.full().dtype == np.uint8
    assert patch.values.size == (0 if box is None else (box[1] - box[0]) * (box[3] - box[2]))


def test_a_frame_result_reads_and_writes_full_masks():
    mask = np.zeros((30, 40), bool)
    mask[5:9, 10:20] = True
    r = FrameResult(index=3, mask=mask, energy=1.0, is_key=False, probability=(mask * 200).astype(np.uint8))
    assert np.array_equal(r.mask, mask) and r.area == 40 and r.probability.max() == 200
    assert r._mask.values.shape == (4, 10)  # only the object's box is kept
    r.mask = np.zeros_like(mask)
    assert r.area == 0 and not r.mask.any() and r.mask.shape == (30, 40)
    assert FrameResult(0, mask, 0.0, True).probability is None
