import numpy as np
import pytest
import SimpleITK as sitk
import tifffile
from skimage import io as skio

from pfseg.errors import PfsegError
from pfseg.io.readers import natural_key, normalise, read_sequence

from ..helpers import moving_disk_sequence, to_uint8, write_dicom_series, write_png_folder, write_volume


def test_natural_sort_order(tmp_path):
    frames, _ = moving_disk_sequence(n_frames=12)
    names = [f"{t}.png" for t in range(12)]
    write_png_folder(tmp_path / "f", frames, names)
    seq = read_sequence(tmp_path / "f")
    assert seq.names[:3] == ["0.png", "1.png", "2.png"] and seq.names[-1] == "11.png"
    assert natural_key("slice2.png") < natural_key("slice10.png")
    # frame order follows the numbers, not the characters
    means = np.asarray(seq.frames).mean(axis=(1, 2))
    want = normalise(to_uint8(frames).astype(float))[0].mean(axis=(1, 2))
    np.testing.assert_allclose(means, want, atol=1e-6)


def test_colour_images_become_grey(tmp_path):
    folder = tmp_path / "rgb"
    folder.mkdir()
    for t in range(3):
        img = np.zeros((16, 20, 3), np.uint8)
        img[4:10, 5:12] = (200, 100, 50)
        skio.imsave(folder / f"{t}.png", img, check_contrast=False)
    seq = read_sequence(folder)
    assert seq.frames.shape == (3, 16, 20) and seq.frames.dtype == np.float32
    assert 0.0 <= np.asarray(seq.frames).min() and np.asarray(seq.frames).max() <= 1.0


@pytest.mark.parametrize("ext", [".jpg", ".bmp", ".tif"])
def test_other_image_formats(tmp_path, ext):
    frames, _ = moving_disk_sequence(n_frames=3)
    write_png_folder(tmp_path / "f", frames, [f"{t}{ext}" for t in range(3)])
    assert read_sequence(tmp_path / "f").frames.shape == (3, 40, 48)


def test_multipage_tiff(tmp_path):
    frames, _ = moving_disk_sequence(n_frames=5)
    tifffile.imwrite(tmp_path / "stack.tif", to_uint8(frames))
    seq = read_sequence(tmp_path / "stack.tif")
    assert seq.kind == "tiff" and seq.frames.shape == (5, 40, 48)


@pytest.mark.parametrize("axis, shape", [("z", (6, 7, 8)), ("y", (7, 6, 8)), ("x", (8, 6, 7))])
def test_volume_axes(tmp_path, axis, shape):
    vol = np.arange(6 * 7 * 8, dtype=np.float32).reshape(6, 7, 8)
    write_volume(tmp_path / "v.mha", vol)
    seq = read_sequence(tmp_path / "v.mha", axis=axis, percentiles=(0, 100))
    assert seq.frames.shape == shape
    expected = np.moveaxis(vol, {"z": 0, "y": 1, "x": 2}[axis], 0)
    np.testing.assert_allclose(seq.frames, expected / vol.max(), atol=1e-6)


@pytest.mark.parametrize("ext", [".nii", ".nii.gz", ".mha", ".nrrd"])
def test_volume_geometry_is_kept(tmp_path, ext):
    vol = np.random.default_rng(0).uniform(0, 100, (5, 9, 11)).astype(np.float32)
    direction = (0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
    img = write_volume(tmp_path / f"v{ext}", vol, direction=direction)
    seq = read_sequence(tmp_path / f"v{ext}")
    g = seq.geometry
    assert g.size == img.GetSize() and g.mask_ext == ext
    np.testing.assert_allclose(g.spacing, img.GetSpacing(), rtol=1e-6)
    np.testing.assert_allclose(g.origin, img.GetOrigin(), atol=1e-5)
    np.testing.assert_allclose(g.direction, direction, atol=1e-6)
    # physical coordinates of pixel (row 2, col 3) of frame 4 match ITK's own transform
    want = img.TransformContinuousIndexToPhysicalPoint((3.0, 2.0, 4.0))
    np.testing.assert_allclose(g.physical_points(4, [[2.0, 3.0]])[0], want, atol=1e-5)


def test_dicom_series_ordered_by_position(tmp_path):
    vol = (np.arange(6)[:, None, None] * 100 + np.zeros((6, 10, 12))).astype(np.int16)
    write_dicom_series(tmp_path / "dcm", vol)
    seq = read_sequence(tmp_path / "dcm", percentiles=(0, 100))
    assert seq.kind == "dicom" and seq.frames.shape == (6, 10, 12)
    np.testing.assert_allclose(seq.frames[:, 0, 0], np.arange(6) / 5, atol=1e-6)
    assert seq.geometry.mask_ext == ".mha"
    np.testing.assert_allclose(seq.geometry.spacing, (0.8, 0.9, 2.5), atol=1e-4)


def test_dicom_several_series_needs_a_choice(tmp_path):
    vol = np.zeros((3, 8, 8), np.int16)
    write_dicom_series(tmp_path / "dcm", vol, series_uid="1.2.3.4")
    write_dicom_series(tmp_path / "dcm2", vol + 5, series_uid="1.2.3.5")
    for f in (tmp_path / "dcm2").iterdir():
        f.rename(tmp_path / "dcm" / ("b_" + f.name))
    with pytest.raises(PfsegError, match=r"holds 2 DICOM series \(1\.2\.3\.4, 1\.2\.3\.5\); choose one with --series"):
        read_sequence(tmp_path / "dcm")
    assert read_sequence(tmp_path / "dcm", series="1.2.3.5").frames.shape == (3, 8, 8)
    with pytest.raises(PfsegError, match=r"series '9\.9' is not in"):
        read_sequence(tmp_path / "dcm", series="9.9")


def test_window_normalisation():
    frames = np.array([[[-200.0, 0.0], [100.0, 400.0]]])
    out, rng = normalise(frames, window=(-100, 300))
    np.testing.assert_allclose(out[0], [[0, 0.25], [0.5, 1]])
    assert rng == (-100, 300)


def test_constant_sequence_normalises_without_division_by_zero():
    out, _ = normalise(np.full((2, 4, 4), 7.0))
    assert np.isfinite(out).all()


# --- bad input -----------------------------------------------------------------------------


def test_missing_path(tmp_path):
    with pytest.raises(PfsegError, match="does not exist"):
        read_sequence(tmp_path / "nope")


def test_empty_folder(tmp_path):
    with pytest.raises(PfsegError, match="holds no images"):
        read_sequence(tmp_path)


def test_corrupt_image(tmp_path):
    frames, _ = moving_disk_sequence(n_frames=3)
    write_png_folder(tmp_path / "f", frames)
    (tmp_path / "f" / "1.png").write_bytes(b"not a png at all")
    with pytest.raises(PfsegError, match=r"cannot read image .*1\.png"):
        read_sequence(tmp_path / "f")


def test_frames_of_different_sizes(tmp_path):
    frames, _ = moving_disk_sequence(n_frames=3)
    write_png_folder(tmp_path / "f", frames)
    skio.imsave(tmp_path / "f" / "3.png", np.zeros((10, 10), np.uint8), check_contrast=False)
    with pytest.raises(PfsegError, match=r"frames differ in size \(0\.png is 40x48, 3\.png is 10x10\)"):
        read_sequence(tmp_path / "f")


@pytest.mark.parametrize("ext", [".mha", ".nrrd"])
def test_nan_voxels(tmp_path, ext):
    vol = np.ones((4, 8, 8), np.float32)
    vol[2, 3, 3] = np.nan
    vol[1, 1, 1] = np.inf
    write_volume(tmp_path / f"v{ext}", vol)
    with pytest.raises(PfsegError, match=r"has 2 NaN/Inf values in 2 frame\(s\): 1, 2; .*input.nan: fill"):
        read_sequence(tmp_path / f"v{ext}")
    filled = read_sequence(tmp_path / f"v{ext}", nan="fill", window=(0, 2))
    assert np.isfinite(filled.frames).all() and filled.frames[2, 3, 3] == pytest.approx(0.5)
    vol[3] = np.nan  # a frame of nothing but NaN cannot be filled
    write_volume(tmp_path / f"w{ext}", vol)
    with pytest.raises(PfsegError, match="frame 3 holds no finite value"):
        read_sequence(tmp_path / f"w{ext}", nan="fill")


def test_nan_in_float_tiff_frames(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    for t in range(3):
        a = np.ones((8, 8), np.float32)
        if t == 2:
            a[0, 0] = np.nan
        tifffile.imwrite(folder / f"{t}.tif", a)
    with pytest.raises(PfsegError, match=r"1 NaN/Inf values in 1 frame\(s\): 2;"):
        read_sequence(folder)


def test_unknown_file_type(tmp_path):
    p = tmp_path / "data.xyz"
    p.write_text("x")
    with pytest.raises(PfsegError, match="unknown file type '.xyz'"):
        read_sequence(p)


def test_corrupt_volume(tmp_path):
    p = tmp_path / "v.nii.gz"
    p.write_bytes(b"\x1f\x8b garbage")
    with pytest.raises(PfsegError, match="cannot read volume"):
        read_sequence(p)


def test_two_d_volume_is_refused(tmp_path):
    sitk.WriteImage(sitk.GetImageFromArray(np.zeros((8, 8), np.float32)), str(tmp_path / "flat.mha"))
    with pytest.raises(PfsegError, match="expected a 3-D scalar volume"):
        read_sequence(tmp_path / "flat.mha")


def test_video_without_extra_names_it(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "imageio_ffmpeg":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    p = tmp_path / "clip.mp4"
    p.write_bytes(b"")
    with pytest.raises(PfsegError, match=r"needs the optional extra: pip install 'pfseg\[video\]'"):
        read_sequence(p)


def test_video_frames(tmp_path):
    iio = pytest.importorskip("imageio.v3")
    pytest.importorskip("imageio_ffmpeg")
    frames, _ = moving_disk_sequence(n_frames=6, shape=(48, 64))
    iio.imwrite(
        tmp_path / "clip.mp4",
        np.repeat(to_uint8(frames)[..., None], 3, axis=-1),
        plugin="FFMPEG",
        fps=5,
        codec="libx264",
        macro_block_size=16,
    )
    seq = read_sequence(tmp_path / "clip.mp4")
    assert seq.kind == "video" and seq.frames.shape == (6, 48, 64)


def test_a_folder_mixing_bit_depths_is_refused_and_colour_among_grey_is_read(tmp_path):
    """8- and 16-bit frames would share one intensity scale; a colour frame among 8-bit grey ones is fine."""
    frames = to_uint8(moving_disk_sequence(n_frames=3)[0])
    (tmp_path / "mix").mkdir()
    skio.imsave(tmp_path / "mix" / "0.png", frames[0], check_contrast=False)
    skio.imsave(tmp_path / "mix" / "1.png", np.stack([frames[1]] * 3, axis=-1), check_contrast=False)
    assert len(read_sequence(tmp_path / "mix")) == 2
    skio.imsave(tmp_path / "mix" / "2.png", frames[2].astype(np.uint16) * 250, check_contrast=False)
    with pytest.raises(PfsegError, match=r"frames differ in type \(0.png is uint8, 2.png is uint16\)"):
        read_sequence(tmp_path / "mix")
    (tmp_path / "mix" / "0.png").unlink()  # a colour 8-bit frame first: its file's type counts, not its grey's
    with pytest.raises(PfsegError, match=r"frames differ in type \(1.png is uint8, 2.png is uint16\)"):
        read_sequence(tmp_path / "mix")


def test_axis_is_refused_for_inputs_of_2d_frames(tmp_path):
    write_png_folder(tmp_path / "f", moving_disk_sequence(n_frames=3)[0])
    with pytest.raises(PfsegError, match=r"--axis x slices a volume, and .* \(folder\) holds 2-D frames"):
        read_sequence(tmp_path / "f", axis="x")
    assert read_sequence(tmp_path / "f", axis="z").geometry.axis == "z"


def test_series_is_refused_for_a_file_input(tmp_path):
    write_volume(tmp_path / "v.nii.gz", moving_disk_sequence(n_frames=3)[0])
    with pytest.raises(PfsegError, match=r"--series picks a DICOM series in a folder, and .* is a file"):
        read_sequence(tmp_path / "v.nii.gz", series="1.2.3")
