import numpy as np
import pytest
from skimage import io as skio

from pfseg.errors import PfsegError
from pfseg.init import initial_masks
from pfseg.io.readers import read_sequence

from .helpers import dice, disk, moving_disk_sequence, write_png_folder, write_volume


@pytest.fixture
def seq(tmp_path):
    frames, truth = moving_disk_sequence(n_frames=4)
    write_png_folder(tmp_path / "f", frames)
    s = read_sequence(tmp_path / "f")
    s.truth = truth
    return s


def test_circle_is_column_row(seq):
    (mask,) = initial_masks("circle:16,15,5", seq).values()
    rows, cols = np.nonzero(mask)
    assert rows.mean() == pytest.approx(15, abs=0.01) and cols.mean() == pytest.approx(16, abs=0.01)


def test_box_is_column_row(seq):
    mask = initial_masks("box:10,5,20,8", seq)[0]
    rows, cols = np.nonzero(mask)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (5, 8, 10, 20)


def test_mask_image(seq, tmp_path):
    skio.imsave(tmp_path / "m.png", (seq.truth[0] * 255).astype(np.uint8), check_contrast=False)
    assert np.array_equal(initial_masks(str(tmp_path / "m.png"), seq)[0], seq.truth[0])


def test_auto_finds_the_bright_disk(seq):
    mask = initial_masks("auto", seq)[0]
    assert dice(mask, seq.truth[0]) > 0.9


def test_auto_with_point_keeps_that_component(tmp_path):
    shape = (40, 60)
    truth = disk(shape, 20, 15, 7) | disk(shape, 20, 45, 9)
    frames = np.stack([0.2 + 0.6 * truth] * 3)
    write_png_folder(tmp_path / "f", frames)
    s = read_sequence(tmp_path / "f")
    left = initial_masks("auto", s, point="15,20")[0]
    assert dice(left, disk(shape, 20, 15, 7)) > 0.9
    largest = initial_masks("auto", s)[0]
    assert dice(largest, disk(shape, 20, 45, 9)) > 0.9


def test_label_volume_key_frames(tmp_path):
    vol = np.zeros((7, 20, 24), np.float32)
    write_volume(tmp_path / "v.mha", vol + np.arange(7)[:, None, None])
    labels = np.zeros((7, 20, 24), np.uint8)
    labels[3, 5:10, 6:12] = 1
    labels[5, 8:12, 6:12] = 2
    write_volume(tmp_path / "l.mha", labels)
    s = read_sequence(tmp_path / "v.mha")
    keys = initial_masks(str(tmp_path / "l.mha"), s)
    assert sorted(keys) == [3, 5] and keys[3].sum() == 30


@pytest.mark.parametrize(
    "spec, message",
    [
        ("circle:1,2", r"expected 3 numbers as circle:X,Y,R"),
        ("circle:a,b,c", r"expected 3 numbers"),
        ("circle:10,10,0", r"radius must be > 0"),
        ("circle:100,10,3", r"centre outside the 48x40 \(columns x rows\) image"),
        ("box:60,50,70,60", r"the region lies outside the 48x40"),
        ("box:5,5,3,8", r"need X0 < X1 and Y0 < Y1"),
        ("box:-10,-10,100,100", r"covers the whole image"),
        ("blob:1,2,3", r"unknown kind 'blob'"),
        ("nofile.png", r"no such file"),
    ],
)
def test_bad_specs(seq, spec, message):
    with pytest.raises(PfsegError, match=message):
        initial_masks(spec, seq)


def test_mask_of_wrong_size(seq, tmp_path):
    skio.imsave(tmp_path / "m.png", np.full((10, 10), 255, np.uint8), check_contrast=False)
    with pytest.raises(PfsegError, match=r"mask is 10x10 \(columns x rows\) but frames are 48x40"):
        initial_masks(str(tmp_path / "m.png"), seq)


def test_empty_mask(seq, tmp_path):
    skio.imsave(tmp_path / "m.png", np.zeros((40, 48), np.uint8), check_contrast=False)
    with pytest.raises(PfsegError, match=r"mask is empty"):
        initial_masks(str(tmp_path / "m.png"), seq)


def test_label_volume_on_another_grid(tmp_path):
    write_volume(tmp_path / "v.mha", np.zeros((4, 10, 12), np.float32))
    labels = np.zeros((4, 10, 12), np.uint8)
    labels[1, 2:5, 2:5] = 1
    write_volume(tmp_path / "l.mha", labels, spacing=(1.0, 0.9, 2.5))
    s = read_sequence(tmp_path / "v.mha")
    with pytest.raises(
        PfsegError, match=r"not on the input's grid \(spacing \(1\.0, 0\.9, 2\.5\) vs \(0\.8, 0\.9, 2\.5\)\)"
    ):
        initial_masks(str(tmp_path / "l.mha"), s)
    write_volume(tmp_path / "l2.mha", np.zeros((4, 10, 12), np.uint8))
    with pytest.raises(PfsegError, match="label volume is empty"):
        initial_masks(str(tmp_path / "l2.mha"), s)


def test_point_needs_auto(seq):
    with pytest.raises(PfsegError, match="--point only applies to --init auto"):
        initial_masks("circle:10,10,3", seq, point="3,3")
    with pytest.raises(PfsegError, match="--point 100,3: outside"):
        initial_masks("auto", seq, point="100,3")


def test_colour_masks_are_read_as_masks_not_mixed_to_grey(tmp_path, seq):
    """A colour mask's channels are not mixed into grey (255 would become 254.99..., no label value)."""
    from pfseg.init import initial_objects

    m = (seq.truth[0] * 255).astype(np.uint8)
    zero = np.zeros_like(m)
    half = m.shape[0] // 2
    two = np.stack([m, zero, zero], axis=-1)  # red below the middle row, green above it
    two[:half] = np.stack([zero[:half], m[:half], zero[:half]], axis=-1)
    for name, image in (("white", np.stack([m] * 3, axis=-1)), ("red", np.stack([m, zero, zero], axis=-1))):
        skio.imsave(tmp_path / f"{name}.png", image, check_contrast=False)
        for labels in ("each", "union"):  # one colour: one object either way
            objects = initial_objects(str(tmp_path / f"{name}.png"), seq, labels=labels)
            assert list(objects) == [0] and dice(objects[0][0], seq.truth[0]) == 1.0, (name, labels)
    skio.imsave(tmp_path / "two.png", two, check_contrast=False)
    with pytest.raises(PfsegError, match=r"colours are no label values; .* or set init.labels: union"):
        initial_objects(str(tmp_path / "two.png"), seq, labels="each")
    assert dice(initial_objects(str(tmp_path / "two.png"), seq, labels="union")[0][0], seq.truth[0]) == 1.0
