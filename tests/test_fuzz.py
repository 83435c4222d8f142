"""Fuzz and property tests: arbitrary input gives a clean error or a valid result, never a crash or a hang."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfseg.config import config_from_dict, load_config, parse_override
from pfseg.errors import PfsegError
from pfseg.init import initial_masks
from pfseg.io.readers import read_sequence
from pfseg.levelset import band_sdf_from_polygons, mask_polygons, resample_closed, sdf_from_polygons
from pfseg.smoothing import prepared_contour

from .helpers import moving_disk_sequence, write_dicom_series, write_png_folder, write_volume

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FAST
@given(st.text(max_size=200))
def test_config_yaml_of_any_text(text):
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return  # the loader reports YAML errors itself (read_yaml); here: whatever parses
    try:
        config_from_dict(data)
    except PfsegError:
        pass


@FAST
@given(
    st.recursive(
        st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=8),
        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=12), inner, max_size=4),
        max_leaves=12,
    )
)
def test_config_of_any_structure(data):
    for candidate in (data, {"tracker": data}, {"energy": {"potential": data}}, {"input": {"window": data}}):
        try:
            config_from_dict(candidate)
        except PfsegError:
            pass


@FAST
@given(st.text(max_size=60))
def test_set_parser_of_any_string(text):
    try:
        parse_override(text)
        load_config(overrides=[text])
    except PfsegError:
        pass


@pytest.fixture(scope="module")
def small_sequence(tmp_path_factory):
    folder = tmp_path_factory.mktemp("seq")
    frames, _ = moving_disk_sequence(n_frames=3, shape=(24, 28), noise=0.05)
    write_png_folder(folder, frames)
    return read_sequence(folder)


@FAST
@given(
    st.one_of(
        st.text(max_size=40),
        st.builds(
            lambda k, a: f"{k}:{','.join(str(x) for x in a)}",
            st.sampled_from(["circle", "box"]),
            st.lists(st.one_of(st.integers(-50, 80), st.floats(-1e3, 1e3), st.text(max_size=3)), max_size=5),
        ),
    )
)
def test_init_specs_of_any_string(small_sequence, spec):
    try:
        keys = initial_masks(spec, small_sequence, auto_iterations=5)
    except PfsegError:
        return
    assert keys and all(m.shape == (24, 28) and m.any() for m in keys.values())


def _sample_files(root: Path):
    frames, _ = moving_disk_sequence(n_frames=3, shape=(20, 22), noise=0.05)
    write_png_folder(root / "png", frames)
    import tifffile

    tifffile.imwrite(root / "stack.tif", (frames * 1000).astype(np.uint16), photometric="minisblack")
    write_volume(root / "vol.nii.gz", frames)
    write_volume(root / "vol.nii", frames)
    write_dicom_series(root / "dicom", (frames * 1000).astype(np.int16))
    return [
        sorted((root / "png").iterdir())[1],
        root / "stack.tif",
        root / "vol.nii.gz",
        root / "vol.nii",
        sorted((root / "dicom").iterdir())[1],
    ]


@pytest.fixture(scope="module")
def sample_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("files")
    return root, _sample_files(root)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    which=st.integers(0, 4),
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=6),
)
def test_readers_on_truncated_or_corrupted_files(sample_files, tmp_path_factory, which, cut, flips):
    root, files = sample_files
    original = files[which]
    work = tmp_path_factory.mktemp("case")
    # the input as pfseg sees it: the folder (png, dicom) or the file, with one file damaged
    if original.parent.name in ("png", "dicom"):
        target_dir = work / original.parent.name
        shutil.copytree(original.parent, target_dir)
        damaged, source = target_dir / original.name, target_dir
    else:
        damaged = work / original.name
        shutil.copy(original, damaged)
        source = damaged
    data = bytearray(damaged.read_bytes())
    data = data[: int(len(data) * cut)] if cut < 1.0 else data
    for pos, value in flips:
        if data:
            data[int(pos * (len(data) - 1))] = value
    damaged.write_bytes(bytes(data))
    try:
        seq = read_sequence(source)
    except PfsegError:
        return
    assert np.isfinite(seq.frames).all() and seq.frames.ndim == 3 and len(seq) >= 1


points = st.lists(
    st.tuples(st.floats(-5, 40, allow_nan=False), st.floats(-5, 40, allow_nan=False)), min_size=0, max_size=12
)


@FAST
@given(st.lists(points, min_size=0, max_size=3))
def test_polygons_of_any_shape_through_the_level_set_conversions(polys):
    """Self-intersecting, zero-area, one-point or empty polygons: a ValueError or finite, valid output."""
    arrays = [np.array(p, dtype=float).reshape(-1, 2) for p in polys]
    try:
        sdf = sdf_from_polygons(arrays, (30, 32))
        assert sdf.shape == (30, 32) and np.isfinite(sdf).all()
    except ValueError:
        pass
    try:
        sdf = band_sdf_from_polygons(arrays, (30, 32), 4.0)
        assert sdf.shape == (30, 32) and np.isfinite(sdf).all() and np.abs(sdf).max() <= 4.0
        mask_polygons(sdf < 0)
    except ValueError:
        pass
    for a in arrays:
        try:
            out = resample_closed(a, 16)
            assert out.shape == (16, 2) and np.isfinite(out).all()
        except ValueError:
            pass
    c = prepared_contour(arrays)
    points_, normals, s, following, area = c.points, c.normals, c.s, c.following, c.area
    assert np.isfinite(points_).all() and np.isfinite(normals).all() and np.isfinite(area)
    assert len(following) == len(points_) and ((s >= 0) & (s <= 1)).all()
