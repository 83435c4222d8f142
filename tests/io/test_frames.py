"""Frames made one at a time, held or streamed, against the whole-array normalisation they replace."""

import numpy as np
import pytest

from pfseg.errors import PfsegError
from pfseg.io import frames as frames_mod
from pfseg.io.frames import Frames, InMemory, Streamed, intensity_of
from pfseg.io.readers import read_sequence

from ..helpers import to_uint8, write_png_folder, write_volume


def whole_array_normalised(raw, percentiles=(1.0, 99.0), samples=frames_mod.PERCENTILE_SAMPLES, stats=np.float32):
    """The reference: the sequence as one array (``stats``: float32, or float64 as video and single images
    were decoded), percentiles of every step-th voxel, then one float32 array normalised in place."""
    measured = raw.astype(stats)
    flat = measured.reshape(-1)
    step = max(1, flat.size // samples)
    lo, hi = (float(v) for v in np.percentile(flat[::step], percentiles))
    if hi <= lo:
        lo, hi = float(measured.min()), float(measured.max())
    if hi <= lo:
        hi = lo + 1.0
    frames = measured.astype(np.float32)
    frames -= np.float32(lo)
    frames /= np.float32(hi - lo)
    np.clip(frames, 0.0, 1.0, out=frames)
    return frames, (lo, hi)


def _raw_volume(dtype, shape=(9, 13, 11), seed=0):
    rng = np.random.default_rng(seed)
    return (rng.normal(300, 120, shape)).clip(0, None).astype(dtype)


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.float32, np.float64])
def test_frames_are_bitwise_the_whole_array_normalisation(monkeypatch, dtype):
    # a small sample budget so that the subsample's step crosses frame boundaries
    monkeypatch.setattr(frames_mod, "PERCENTILE_SAMPLES", 97)
    raw = _raw_volume(dtype)
    want, (lo, hi) = whole_array_normalised(raw, samples=97)
    for source in (InMemory(raw), Streamed(len(raw), raw.shape[1:], raw.dtype, lambda a, b: raw[a:b], slab=4)):
        intensity = intensity_of(source, "test")
        assert (intensity.lo, intensity.hi) == (lo, hi)
        frames = Frames(source, intensity)
        assert frames.shape == raw.shape and len(frames) == len(raw)
        assert all(np.array_equal(frames[t], want[t]) for t in (0, 4, 8, -1))
        assert np.array_equal(np.asarray(frames), want) and frames[2].dtype == np.float32


def test_float64_input_is_measured_in_float64(monkeypatch):
    monkeypatch.setattr(frames_mod, "PERCENTILE_SAMPLES", 97)
    raw = np.random.default_rng(3).normal(120.0, 40.0, (5, 13, 11))
    want, (lo, hi) = whole_array_normalised(raw, samples=97, stats=np.float64)
    intensity = intensity_of(InMemory(raw), "t", stats_dtype=np.float64)
    assert (intensity.lo, intensity.hi) == (lo, hi)
    assert np.array_equal(np.asarray(Frames(InMemory(raw.astype(np.float32)), intensity)), want)
    from pfseg.io.readers import normalise

    assert np.array_equal(normalise(raw)[0], want) and normalise(raw)[1] == (lo, hi)


def test_a_colour_image_is_measured_as_it_was_decoded(tmp_path):
    from skimage import io as skio
    from skimage.color import rgb2gray

    rgb = (np.random.default_rng(4).random((30, 40, 3)) * 255).astype(np.uint8)
    skio.imsave(tmp_path / "c.png", rgb, check_contrast=False)
    want, _ = whole_array_normalised(rgb2gray(rgb.astype(np.float64))[None], stats=np.float64)
    assert np.array_equal(np.asarray(read_sequence(tmp_path / "c.png").frames), want)


def test_integers_beyond_float32s_precision_in_the_min_max_fallback():
    raw = np.full((2, 6, 6), 2**24 + 4, np.int32)
    raw[0, 0, 0], raw[1, 0, 0] = 2**24 + 1, 2**24 + 7
    want, (lo, hi) = whole_array_normalised(raw, percentiles=(50, 50))
    intensity = intensity_of(InMemory(raw), "t", percentiles=(50, 50))
    assert (intensity.lo, intensity.hi) == (lo, hi)
    assert np.array_equal(np.asarray(Frames(InMemory(raw), intensity)), want)


def test_a_constant_sequence_and_a_fixed_window():
    raw = np.full((3, 5, 6), 7, np.int16)
    assert np.array_equal(np.asarray(Frames(InMemory(raw), intensity_of(InMemory(raw), "t"))), np.zeros(raw.shape))
    windowed = intensity_of(InMemory(raw), "t", window=(0, 14))
    assert (windowed.lo, windowed.hi) == (0.0, 14.0) and Frames(InMemory(raw), windowed)[1][0, 0] == 0.5


def test_a_streamed_source_reads_each_slab_once_in_order():
    raw = _raw_volume(np.int16, shape=(10, 6, 7))
    reads = []

    def read(a, b):
        reads.append((a, b))
        return raw[a:b]

    source = Streamed(10, (6, 7), np.int16, read, slab=4)
    frames = Frames(source, intensity_of(source, "t"))
    reads.clear()
    for t in list(range(5, 10)) + list(range(4, -1, -1)):  # forward, then backward from a key frame
        frames[t]
    assert reads == [(4, 8), (8, 10), (4, 8), (0, 4)]
    with pytest.raises(IndexError):
        frames[10]


@pytest.mark.parametrize("ext", [".mha", ".nii.gz", ".nii"])
def test_a_volume_streamed_from_its_file_equals_it_read_whole(tmp_path, ext):
    vol = _raw_volume(np.int16, shape=(40, 12, 10))
    write_volume(tmp_path / f"v{ext}", vol)
    held = read_sequence(tmp_path / f"v{ext}")
    streamed = read_sequence(tmp_path / f"v{ext}", stream_above_mb=0)
    assert streamed.frames.streamed and not held.frames.streamed
    assert np.array_equal(np.asarray(held.frames), np.asarray(streamed.frames))
    assert held.geometry == streamed.geometry and held.intensity_range == streamed.intensity_range
    want, _ = whole_array_normalised(vol)
    assert np.array_equal(np.asarray(held.frames), want)


@pytest.mark.parametrize("ext, compressed", [(".mha", True), (".nrrd", False)])
def test_files_simpleitk_reads_whole_are_read_whole(tmp_path, ext, compressed):
    import SimpleITK as sitk

    vol = _raw_volume(np.int16, shape=(12, 8, 9))
    sitk.WriteImage(sitk.GetImageFromArray(vol), str(tmp_path / f"v{ext}"), compressed)
    seq = read_sequence(tmp_path / f"v{ext}", stream_above_mb=0)
    assert not seq.frames.streamed and np.array_equal(np.asarray(seq.frames), whole_array_normalised(vol)[0])


def test_other_axes_are_read_whole(tmp_path):
    write_volume(tmp_path / "v.mha", _raw_volume(np.int16, shape=(8, 12, 10)))
    seq = read_sequence(tmp_path / "v.mha", axis="x", stream_above_mb=0)
    assert not seq.frames.streamed and seq.frames.shape == (10, 8, 12)


def test_an_image_folder_streamed_equals_it_read_whole(tmp_path):
    frames = np.random.default_rng(1).random((7, 16, 20))
    write_png_folder(tmp_path / "f", frames)
    held = read_sequence(tmp_path / "f")
    streamed = read_sequence(tmp_path / "f", stream_above_mb=0)
    assert streamed.frames.streamed and np.array_equal(np.asarray(held.frames), np.asarray(streamed.frames))
    want, _ = whole_array_normalised(to_uint8(frames))
    assert np.array_equal(np.asarray(held.frames), want)


def test_streamed_frames_of_another_size_are_refused(tmp_path):
    write_png_folder(tmp_path / "f", np.random.default_rng(1).random((3, 16, 20)))
    write_png_folder(tmp_path / "g", np.random.default_rng(1).random((1, 16, 21)), names=["9.png"])
    (tmp_path / "g" / "9.png").rename(tmp_path / "f" / "9.png")
    with pytest.raises(PfsegError, match="frames differ in size"):
        read_sequence(tmp_path / "f", stream_above_mb=0)


def test_nan_voxels_of_a_streamed_volume(tmp_path):
    vol = np.ones((6, 8, 8), np.float32)
    vol[2, 3, 3] = np.nan
    write_volume(tmp_path / "v.mha", vol)
    with pytest.raises(PfsegError, match=r"has 1 NaN/Inf values in 1 frame\(s\): 2;"):
        read_sequence(tmp_path / "v.mha", stream_above_mb=0)
    filled = read_sequence(tmp_path / "v.mha", nan="fill", window=(0, 2), stream_above_mb=0)
    assert filled.frames[2][3, 3] == pytest.approx(0.5) and np.isfinite(np.asarray(filled.frames)).all()


def test_freed_memory_goes_back_to_the_system_where_there_is_glibc():
    from pfseg import memory

    if memory._libc() is None:
        pytest.skip("no glibc: the allocator is left as it is")
    memory.use_one_arena()
    blocks = [np.ones(20_000 + k) for k in range(300)]  # 50 MB of heap blocks under the mmap threshold
    del blocks
    assert memory.release_freed()


def test_a_streamed_nii_gz_is_unpacked_once_and_the_copy_removed(tmp_path, monkeypatch):
    import gc
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    vol = _raw_volume(np.int16, shape=(20, 12, 10))
    write_volume(tmp_path / "v.nii.gz", vol)
    seq = read_sequence(tmp_path / "v.nii.gz", stream_above_mb=0)
    assert seq.frames.streamed and [p.suffix for p in (tmp_path / "tmp").glob("pfseg-frames-*/*")] == [".nii"]
    assert np.array_equal(np.asarray(seq.frames), whole_array_normalised(vol)[0])
    del seq
    gc.collect()
    assert not list((tmp_path / "tmp").iterdir())


def test_a_truncated_nii_gz_streamed_is_a_clean_error(tmp_path):
    write_volume(tmp_path / "v.nii.gz", _raw_volume(np.int16, shape=(40, 30, 30)))
    data = (tmp_path / "v.nii.gz").read_bytes()
    (tmp_path / "cut.nii.gz").write_bytes(data[: len(data) // 2])
    with pytest.raises(PfsegError, match="cannot (unpack|read) volume"):
        read_sequence(tmp_path / "cut.nii.gz", stream_above_mb=0)
