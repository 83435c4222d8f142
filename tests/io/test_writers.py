"""contours.json written a frame at a time is the text json.dump writes of the whole document."""

import json

import numpy as np
import pytest

from pfseg.io.readers import Geometry
from pfseg.io.writers import CONTOUR_COORDINATES, CONTOURS_SCHEMA_VERSION, frame_contours, write_contours, write_json

VOLUME = Geometry((30, 40), size=(40, 30, 3), spacing=(0.5, 0.7, 2.0), origin=(1.0, -2.0, 3.0),
                  direction=(1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0))  # fmt: skip


@pytest.mark.parametrize("n_frames", [0, 1, 4])
@pytest.mark.parametrize("geometry", [VOLUME, Geometry((30, 40))])
def test_streamed_contours_are_the_whole_document(tmp_path, n_frames, geometry):
    masks = np.zeros((n_frames, 30, 40), bool)
    masks[:, 5:12, 8:20] = True
    masks[1:2, 20:25, 30:36] = True  # a second component
    if n_frames:
        masks[-1] = False  # an empty frame
    document = {
        "schema_version": CONTOURS_SCHEMA_VERSION,
        "coordinates": CONTOUR_COORDINATES,
        "frames": [frame_contours(t, m, geometry) for t, m in enumerate(masks)],
    }
    write_json(tmp_path / "whole.json", document)
    write_contours(tmp_path / "streamed.json", masks, geometry)
    assert (tmp_path / "streamed.json").read_text(encoding="utf-8") == (tmp_path / "whole.json").read_text(
        encoding="utf-8"
    )
    assert json.loads((tmp_path / "streamed.json").read_text(encoding="utf-8")) == document
