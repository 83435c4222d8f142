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


@pytest.mark.parametrize("shape", [(144, 256), (256, 144), (64, 64)])
def test_overview_titles_stay_clear_of_the_pictures(shape):
    """A 24-frame wide video drew its second row's titles under the first row's pictures."""
    import matplotlib.pyplot as plt

    from pfseg.io.overview import overview_figure

    frames = np.zeros((24, *shape))
    masks = np.zeros((24, *shape), bool)
    masks[:, 10:30, 10:30] = True
    fig = overview_figure(frames, masks, keys={0}, n_show=12, title="pfseg deform_pfmt: clip.mp4")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    pictures = [ax for ax in fig.axes if ax.images]
    for ax in pictures:
        title = ax.title.get_window_extent(renderer)
        for other in pictures:
            assert not title.overlaps(other.get_window_extent(renderer)), ax.get_title()
    plt.close(fig)


def test_an_output_that_holds_an_input_is_refused(tmp_path):
    """Replacing such an output would delete the input: the input itself, its folder, or a folder above it."""
    from pfseg.errors import PfsegError
    from pfseg.io.writers import atomic_output_dir, check_output_dir

    (tmp_path / "data" / "frames").mkdir(parents=True)
    (tmp_path / "data" / "frames" / "0.png").write_bytes(b"")
    frames = tmp_path / "data" / "frames"
    for out in (frames, tmp_path / "data", tmp_path):
        with pytest.raises(PfsegError, match="holds the input"):
            check_output_dir(out, True, (frames, "circle:1,2,3", None))
    check_output_dir(tmp_path / "data" / "out", True, (frames,))  # beside the input: fine
    check_output_dir(frames / "out", True, (frames,))  # inside it: nothing of it is replaced
    (tmp_path / "auto").mkdir()  # a folder named as a spec that is not a path: the caller leaves such specs out
    from pfseg.init import spec_path

    assert [spec_path(s) for s in ("auto", "circle:1,2,3", "box:1,2,3,4", None)] == [None] * 4
    check_output_dir(tmp_path / "auto", True, (frames, spec_path("auto")))
    with pytest.raises(PfsegError, match="holds the input"), atomic_output_dir(tmp_path / "data", True, (frames,)):
        pass
    assert (frames / "0.png").exists()


def test_the_output_folder_is_made_as_mkdir_would_make_it(tmp_path):
    """Not tempfile's 0700: collaborators on a shared disk read the outputs as the umask allows."""
    from pfseg.io.writers import atomic_output_dir, umasked

    with atomic_output_dir(tmp_path / "out", False) as tmp:
        (tmp / "a.txt").write_text("x", encoding="utf-8")
    (tmp_path / "plain").mkdir()
    assert (tmp_path / "out").stat().st_mode & 0o777 == umasked(0o777) == (tmp_path / "plain").stat().st_mode & 0o777
