"""End to end through the command line: every input kind, every kind of bad input."""

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk
import tifffile
from skimage import io as skio

from pfseg.cli import main

from .helpers import dice, moving_disk_sequence, to_uint8, write_dicom_series, write_png_folder, write_volume

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def read_masks(out: Path):
    files = sorted((out / "masks").glob("*.png"))
    return np.stack([skio.imread(f) > 0 for f in files]), [f.name for f in files]


def check_outputs(out: Path, n_frames):
    masks, names = read_masks(out)
    assert names == [f"{t:04d}.png" for t in range(n_frames)]
    assert set(np.unique(skio.imread(out / "masks" / names[0]))) <= {0, 255}
    report = json.loads((out / "report.json").read_text())
    contours = json.loads((out / "contours.json").read_text())
    assert report["schema_version"] == 2 and len(report["frames"]) == n_frames
    assert [e["folder"] for e in report["labels"]] == ["."]  # one object: its outputs at the root
    assert [f["area_px"] for f in report["frames"]] == [int(m.sum()) for m in masks]
    assert len(contours["frames"]) == n_frames and contours["frames"][0]["polygons"]
    assert (out / "overview.png").stat().st_size > 1000
    assert not list(out.parent.glob(f".{out.name}.partial-*"))
    return masks, report, contours


@pytest.fixture
def disk_seq():
    return moving_disk_sequence(n_frames=6, shape=(40, 48), noise=0.05)


def test_png_folder(tmp_path, capsys, disk_seq):
    frames, truth = disk_seq
    write_png_folder(tmp_path / "in", frames)
    code, out, err = run(["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "out"], capsys)
    assert code == 0, err
    assert "outputs in" in out
    masks, report, contours = check_outputs(tmp_path / "out", 6)
    assert min(dice(m, t) for m, t in zip(masks[1:], truth[1:])) > 0.9
    assert report["seed"] == 0 and report["config"]["tracker"]["method"] == "deform_pfmt"
    assert {"ess", "modes", "confidence", "suspect"} <= set(report["frames"][3])
    assert (tmp_path / "out" / "particles.npz").exists()
    assert "physical" not in contours["frames"][0]["polygons"][0]
    assert not (tmp_path / "out" / "mask.mha").exists()


@pytest.mark.parametrize("ext", [".nii.gz", ".mha"])
def test_volume_keeps_geometry(tmp_path, capsys, disk_seq, ext):
    frames, truth = disk_seq
    direction = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
    img = write_volume(tmp_path / f"v{ext}", (frames * 1000).astype(np.float32), direction=direction)
    skio.imsave(tmp_path / "init.png", (truth[0] * 255).astype(np.uint8), check_contrast=False)
    code, _, err = run(["track", tmp_path / f"v{ext}", "--init", tmp_path / "init.png", "-o", tmp_path / "out"], capsys)
    assert code == 0, err
    masks, report, contours = check_outputs(tmp_path / "out", 6)
    vol = sitk.ReadImage(str(tmp_path / "out" / f"mask{ext}"))
    assert vol.GetSize() == img.GetSize()
    np.testing.assert_allclose(vol.GetSpacing(), img.GetSpacing(), rtol=1e-6)
    np.testing.assert_allclose(vol.GetOrigin(), img.GetOrigin(), atol=1e-5)
    np.testing.assert_allclose(vol.GetDirection(), direction, atol=1e-6)
    assert np.array_equal(sitk.GetArrayFromImage(vol) > 0, masks)
    # physical points of a contour lie in the plane of their slice
    pts = np.array(contours["frames"][3]["polygons"][0]["physical"])
    want = img.TransformContinuousIndexToPhysicalPoint((0.0, 0.0, 3.0))
    np.testing.assert_allclose(pts[:, 1], want[1], atol=1e-4)  # the slice axis maps to world y here
    assert report["frames"][0]["area_mm2"] == pytest.approx(masks[0].sum() * 0.8 * 0.9)


def test_a_streamed_volume_tracks_as_one_held_in_memory(tmp_path, capsys, disk_seq):
    frames, truth = disk_seq
    write_volume(tmp_path / "v.mha", (frames * 1000).astype(np.int16))
    skio.imsave(tmp_path / "init.png", (truth[0] * 255).astype(np.uint8), check_contrast=False)
    common = ["track", tmp_path / "v.mha", "--init", tmp_path / "init.png", "--set", "tracker.n_particles=8"]
    assert run([*common, "-o", tmp_path / "held"], capsys)[0] == 0
    code, _, err = run([*common, "--set", "input.stream_above_mb=0", "-o", tmp_path / "streamed"], capsys)
    assert code == 0, err
    held, streamed = check_outputs(tmp_path / "held", 6), check_outputs(tmp_path / "streamed", 6)
    assert np.array_equal(held[0], streamed[0])
    assert [f["energy"] for f in held[1]["frames"]] == [f["energy"] for f in streamed[1]["frames"]]
    assert held[2] == streamed[2]


def test_multipage_tiff(tmp_path, capsys, disk_seq):
    frames, truth = disk_seq
    tifffile.imwrite(tmp_path / "s.tif", to_uint8(frames))
    code, _, err = run(["track", tmp_path / "s.tif", "--init", "box:9,8,23,22", "-o", tmp_path / "out"], capsys)
    assert code == 0, err
    masks, _, _ = check_outputs(tmp_path / "out", 6)
    assert dice(masks[-1], truth[-1]) > 0.9


def test_dicom_series_with_shuffled_names(tmp_path, capsys, disk_seq):
    frames, truth = disk_seq
    img = write_dicom_series(tmp_path / "dcm", (frames * 1000).astype(np.int16))
    skio.imsave(tmp_path / "init.png", (truth[0] * 255).astype(np.uint8), check_contrast=False)
    code, _, err = run(["track", tmp_path / "dcm", "--init", tmp_path / "init.png", "-o", tmp_path / "out"], capsys)
    assert code == 0, err
    masks, report, _ = check_outputs(tmp_path / "out", 6)
    assert min(dice(m, t) for m, t in zip(masks, truth)) > 0.9  # slices in position order
    vol = sitk.ReadImage(str(tmp_path / "out" / "mask.mha"))
    assert vol.GetSize() == img.GetSize()
    np.testing.assert_allclose(vol.GetSpacing(), img.GetSpacing(), atol=1e-4)
    np.testing.assert_allclose(vol.GetOrigin(), img.GetOrigin(), atol=1e-4)
    assert report["input"]["kind"] == "dicom"


def test_label_volume_key_slice_in_the_middle(tmp_path, capsys):
    frames, truth = moving_disk_sequence(n_frames=9, shape=(40, 48), noise=0.05)
    write_volume(tmp_path / "v.nii.gz", (frames * 100).astype(np.float32))
    labels = np.zeros(truth.shape, np.uint8)
    labels[4] = truth[4]
    write_volume(tmp_path / "labels.nii.gz", labels)
    code, _, err = run(
        ["track", tmp_path / "v.nii.gz", "--init", tmp_path / "labels.nii.gz", "-o", tmp_path / "o"], capsys
    )
    assert code == 0, err
    masks, report, _ = check_outputs(tmp_path / "o", 9)
    assert report["init"]["key_frames"] == [4]
    assert [f["source"] for f in report["frames"]] == [1, 2, 3, 4, None, 4, 5, 6, 7]
    assert min(dice(m, t) for m, t in zip(masks, truth)) > 0.9


def test_video(tmp_path, capsys):
    iio = pytest.importorskip("imageio.v3")
    pytest.importorskip("imageio_ffmpeg")
    frames, truth = moving_disk_sequence(n_frames=6, shape=(48, 64), noise=0.02)
    iio.imwrite(
        tmp_path / "c.mp4",
        np.repeat(to_uint8(frames)[..., None], 3, -1),
        plugin="FFMPEG",
        fps=5,
        codec="libx264",
        macro_block_size=16,
    )
    code, _, err = run(
        [
            "track",
            tmp_path / "c.mp4",
            "--init",
            "auto",
            "-o",
            tmp_path / "o",
            "-c",
            SAMPLE.parent / "configs" / "video.yaml",
        ],
        capsys,
    )
    assert code == 0, err
    masks, _, _ = check_outputs(tmp_path / "o", 6)
    assert dice(masks[-1], truth[-1]) > 0.85


def test_sample_mri_reaches_reference(tmp_path, capsys):
    code, _, err = run(
        [
            "track",
            SAMPLE / "colin27_ventricles.nii.gz",
            "--init",
            SAMPLE / "colin27_ventricles_init.png",
            "-c",
            SAMPLE.parent / "configs" / "mri.yaml",
            "-o",
            tmp_path / "o",
            "-q",
        ],
        capsys,
    )
    assert code == 0, err
    ref = sitk.GetArrayFromImage(sitk.ReadImage(str(SAMPLE / "colin27_ventricles_reference.nii.gz"))) > 0
    masks, _, _ = check_outputs(tmp_path / "o", len(ref))
    scores = [dice(m, r) for m, r in zip(masks, ref)]
    assert np.mean(scores[1:]) > 0.9 and min(scores[:-1]) > 0.9


def test_synthetic_sample_folder(tmp_path, capsys):
    code, _, err = run(
        [
            "track",
            SAMPLE / "synthetic" / "frames",
            "--init",
            SAMPLE / "synthetic" / "truth" / "0.png",
            "-o",
            tmp_path / "o",
        ],
        capsys,
    )
    assert code == 0, err
    masks, _, _ = check_outputs(tmp_path / "o", 10)
    truth = np.stack([skio.imread(SAMPLE / "synthetic" / "truth" / f"{t}.png") > 0 for t in range(10)])
    assert min(dice(m, t) for m, t in zip(masks, truth)) > 0.9


def test_suspect_frames_are_named_on_stderr(tmp_path, capsys):
    frames, truth = moving_disk_sequence(n_frames=5, shape=(40, 48), noise=0.05)
    frames[3] = 0.2  # the object vanishes from one frame
    write_png_folder(tmp_path / "in", frames)
    code, _, err = run(
        [
            "track",
            tmp_path / "in",
            "--init",
            "circle:16,15,8",
            "-o",
            tmp_path / "out",
            "--set",
            "tracker.n_particles=12",
        ],
        capsys,
    )
    assert code == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert 3 in report["suspect_frames"] and report["frames"][3]["suspect_reasons"]
    assert re.search(r"flagged suspect, check them in overview\.png: [\d, ]*\b3\b", err), err


def test_overwrite_and_refusal(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    args = ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "out", "-q"]
    assert run(args, capsys)[0] == 0
    code, _, err = run(args, capsys)
    assert code == 2 and err.startswith("error: output folder") and "--overwrite" in err
    assert run(args + ["--overwrite", "--set", "levelset.iterations=5"], capsys)[0] == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["config"]["levelset"]["iterations"] == 5


@pytest.mark.parametrize("method", ["deform_pfmt", "affine_pfmt", "condensation", "single"])
def test_every_method_and_probability_maps(tmp_path, capsys, disk_seq, method):
    frames, truth = disk_seq
    write_png_folder(tmp_path / "in", frames)
    code, _, err = run(
        [
            "track",
            tmp_path / "in",
            "--init",
            "circle:16,15,7",
            "-o",
            tmp_path / "out",
            "-q",
            "--method",
            method,
            "--set",
            "output.probability=true",
            "--set",
            "tracker.n_particles=12",
        ],
        capsys,
    )
    assert code == 0, err
    masks, report, _ = check_outputs(tmp_path / "out", 6)
    probs = sorted((tmp_path / "out" / "probability").glob("*.png"))
    assert [p.name for p in probs] == [f"{t:04d}.png" for t in range(6)]
    prob = skio.imread(probs[3])
    assert prob.dtype == np.uint8 and prob.max() == 255
    assert report["method"] == method and report["outputs"]["probability"] == "probability/"
    assert (tmp_path / "out" / "particles.npz").exists() == (method != "single")
    # compile time (numba's first run, or loading its cache) is reported apart from tracking
    timings = report["timings"]
    assert timings["compile"] >= 0 and timings["track"] > 0
    if method != "single":
        assert set(timings["track_phases"]) >= {"propose", "mode_track", "weight", "estimate", "resample"}
        assert sum(timings["track_phases"].values()) <= timings["track"] + 1e-3
    assert min(dice(m, t) for m, t in zip(masks[1:], truth[1:])) > (0.6 if method == "condensation" else 0.9)


def test_same_seed_same_output(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    for name in ("a", "b"):
        assert (
            run(
                ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / name, "--seed", 5, "-q"], capsys
            )[0]
            == 0
        )
    assert np.array_equal(read_masks(tmp_path / "a")[0], read_masks(tmp_path / "b")[0])


# --- bad input: exit 2, one error line, no report ------------------------------------------


def _bad_inputs(tmp_path):
    frames, truth = moving_disk_sequence(n_frames=3)
    good = write_png_folder(tmp_path / "good", frames)
    empty = tmp_path / "empty"
    empty.mkdir()
    corrupt = write_png_folder(tmp_path / "corrupt", frames)
    (corrupt / "1.png").write_bytes(b"garbage")
    sizes = write_png_folder(tmp_path / "sizes", frames)
    skio.imsave(sizes / "9.png", np.zeros((5, 7), np.uint8), check_contrast=False)
    skio.imsave(tmp_path / "small_mask.png", np.full((5, 5), 255, np.uint8), check_contrast=False)
    skio.imsave(tmp_path / "empty_mask.png", np.zeros((40, 48), np.uint8), check_contrast=False)
    (tmp_path / "broken.yaml").write_text("levelset: [1, 2\n")
    (tmp_path / "unknown.yaml").write_text("levelset:\n  iteratons: 3\n")
    (tmp_path / "type.yaml").write_text("levelset:\n  iterations: lots\n")
    (tmp_path / "range.yaml").write_text("levelset:\n  dt: 5\n")
    nan = np.ones((3, 8, 8), np.float32)
    nan[1, 2, 2] = np.nan
    write_volume(tmp_path / "nan.mha", nan)
    write_volume(tmp_path / "nan.nrrd", nan)
    c = "circle:16,15,7"
    return {
        "missing path": ([tmp_path / "nope", "--init", c], "does not exist"),
        "empty folder": ([empty, "--init", c], "holds no images"),
        "corrupt image": ([corrupt, "--init", c], "cannot read image"),
        "frame sizes": ([sizes, "--init", c], "frames differ in size"),
        "init wrong size": ([good, "--init", tmp_path / "small_mask.png"], "mask is 5x5"),
        "init empty": ([good, "--init", tmp_path / "empty_mask.png"], "mask is empty"),
        "init outside": ([good, "--init", "circle:500,500,3"], "centre outside"),
        "box outside": ([good, "--init", "box:100,100,120,120"], "lies outside"),
        "unknown init": ([good, "--init", "polygon:1,2,3"], "unknown kind 'polygon'"),
        "broken yaml": ([good, "--init", c, "-c", tmp_path / "broken.yaml"], "not valid YAML"),
        "missing yaml": ([good, "--init", c, "-c", tmp_path / "none.yaml"], "does not exist"),
        "unknown key": ([good, "--init", c, "-c", tmp_path / "unknown.yaml"], "levelset.iteratons: unknown key"),
        "wrong type": ([good, "--init", c, "-c", tmp_path / "type.yaml"], "levelset.iterations: expected an integer"),
        "out of range": ([good, "--init", c, "-c", tmp_path / "range.yaml"], "levelset.dt: must be <= 1.0"),
        "bad --set": ([good, "--init", c, "--set", "iterations=3"], "expected section.key=value"),
        "bad --set value": ([good, "--init", c, "--set", "energy.potential=cauchy"], "choose one of"),
        "nan mha": ([tmp_path / "nan.mha", "--init", "circle:4,4,2"], "NaN/Inf"),
        "nan nrrd": ([tmp_path / "nan.nrrd", "--init", "circle:4,4,2"], "NaN/Inf"),
        "bad window": ([good, "--init", c, "--window", "5"], "input.window: expected a pair"),
        "infinite window": ([good, "--init", c, "--window", "0,inf"], "input.window: expected finite numbers"),
        "bad method": ([good, "--init", c, "--method", "magic"], "Invalid value for '--method'"),
        "no init": ([good], "Missing option '--init'"),
        "unknown option": ([good, "--init", c, "--colour"], "No such option '--colour'"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "missing path",
        "empty folder",
        "corrupt image",
        "frame sizes",
        "init wrong size",
        "init empty",
        "init outside",
        "box outside",
        "unknown init",
        "broken yaml",
        "missing yaml",
        "unknown key",
        "wrong type",
        "out of range",
        "bad --set",
        "bad --set value",
        "nan mha",
        "nan nrrd",
        "bad window",
        "infinite window",
        "bad method",
        "no init",
        "unknown option",
    ],
)
def test_bad_input_exits_2_with_one_error_line(tmp_path, capsys, case):
    args, message = _bad_inputs(tmp_path)[case]
    out_dir = tmp_path / "out"
    code, _, err = run(["track", *args, "-o", out_dir], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert "Traceback" not in err
    assert not (out_dir / "report.json").exists()
    assert not list(tmp_path.glob(".out.partial-*"))


def test_interrupt_leaves_no_output(tmp_path, capsys, monkeypatch, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    import pfseg.stage_outputs

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pfseg.stage_outputs, "write_overview", interrupted)
    code, _, err = run(["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "out"], capsys)
    assert code == 130 and err.strip() == "error: interrupted; no output was written"
    assert not (tmp_path / "out").exists()
    assert not list(tmp_path.glob(".out.partial-*"))


def test_internal_error_exit_1(tmp_path, capsys, monkeypatch, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    import pfseg.stages

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(pfseg.stages, "track_frames", broken)
    code, _, err = run(["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "out"], capsys)
    assert code == 1 and "internal error: RuntimeError: boom" in err and "Traceback" not in err
    code, _, err = run(
        ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "out", "--debug"], capsys
    )
    assert code == 1 and "Traceback" in err
    # an output folder named --debug is a value, not the flag
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", "--debug"], capsys)
    assert code == 1 and "Traceback" not in err


@pytest.mark.parametrize("command", ["track", "run"])
def test_negative_seed_is_a_usage_error(tmp_path, capsys, command):
    # refused by the option itself, before any input is read (the input does not even exist)
    code, _, err = run(
        [command, tmp_path / "missing", "--init", "circle:16,15,7", "-o", tmp_path / "o", "--seed", -1], capsys
    )
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error:") and "--seed" in lines[0]


def test_report_names_the_command_main_was_given(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    argv = ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "out", "-q"]
    code, _, _ = run(argv, capsys)
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert code == 0 and report["command"] == shlex.join(["pfseg", *map(str, argv)])


def test_help_explains_options_with_examples(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0 and "Example" in out and "track" in out
    code, out, _ = run(["track", "--help"], capsys)
    for option in ("--init", "--axis", "--series", "--window", "--seed", "--overwrite", "--set", "-c", "--quiet"):
        assert option in out
    assert "circle:X,Y,R" in out and "Examples" in out


def test_config_show(capsys, tmp_path):
    code, out, _ = run(["config", "show", "--set", "levelset.iterations=9"], capsys)
    assert code == 0 and "iterations: 9" in out
    code, out, _ = run(["config", "show", "--schema"], capsys)
    assert code == 0 and "potential" in out and "truncated" in out
    code, _, err = run(["config", "show", "--set", "levelset.nope=1"], capsys)
    assert code == 2 and err.startswith("error: levelset.nope: unknown key")


def test_console_script_prints_no_traceback(tmp_path):
    exe = Path(sys.executable).with_name("pfseg")
    proc = subprocess.run(
        [str(exe), "track", str(tmp_path / "missing"), "--init", "auto", "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"error: input {str(tmp_path / 'missing')!r} does not exist"]


def test_smooth_writes_the_track_layout_and_says_what_changed(tmp_path, capsys, disk_seq):
    frames, truth = disk_seq
    write_volume(tmp_path / "in.nii.gz", frames)
    code, _, err = run(
        [
            "track",
            tmp_path / "in.nii.gz",
            "--init",
            "circle:16,15,7",
            "-o",
            tmp_path / "t",
            "--set",
            "tracker.n_particles=16",
            "-q",
        ],
        capsys,
    )
    assert code == 0, err
    code, out, err = run(
        ["smooth", tmp_path / "t", "-o", tmp_path / "s", "--trajectories", "20", "--seed", "3"], capsys
    )
    assert code == 0, err
    assert "smoothed 6 frames" in out and "mean Dice tracked vs smoothed" in out
    masks, report, _ = check_outputs(tmp_path / "s", 6)
    assert (tmp_path / "s" / "mask.nii.gz").is_file() and len(list((tmp_path / "s" / "probability").glob("*.png"))) == 6
    assert report["stage"] == "smooth" and report["smoother"] == {"method": "ffbsi", "trajectories": 20, "moves": None}
    assert not any(f["moved_trajectories"] for f in report["frames"])
    assert report["config"]["smoother"]["seed"] == 3
    assert all(0.0 <= f["dice_tracked_vs_smoothed"] <= 1.0 for f in report["frames"])
    assert min(dice(m, t) for m, t in zip(masks[1:], truth[1:])) > 0.9
    # the same seed gives the same masks; every backward sampler runs
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "s2", "-R", "20", "--seed", "3", "-q"], capsys)
    assert code == 0 and np.array_equal(read_masks(tmp_path / "s2")[0], masks)
    for method in ("rejection", "mcmc"):
        code, _, err = run(
            ["smooth", tmp_path / "t", "-o", tmp_path / method, "-R", "10", "--method", method, "-q"], capsys
        )
        assert code == 0, err
    # --moves: Metropolis-Hastings moves after backward simulation, and the report says what they did
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "m2", "-R", "8", "--moves", "2", "-q"], capsys)
    assert code == 0, err
    moved = json.loads((tmp_path / "m2" / "report.json").read_text(encoding="utf-8"))
    assert moved["smoother"]["moves"]["sweeps"] == 2 and moved["config"]["smoother"]["moves"] == 2
    assert 0 < moved["smoother"]["moves"]["acceptance"] <= 1 and moved["smoother"]["moves"]["proposals"] > 0
    assert any(f["moved_trajectories"] for f in moved["frames"])
    # --halfway-pull: the halfway proposals mode-tracked, recorded in the config
    code, _, err = run(
        ["smooth", tmp_path / "t", "-o", tmp_path / "h", "-R", "8", "--moves", "1", "--halfway-pull", "60", "-q"],
        capsys,
    )
    assert code == 0, err
    pulled = json.loads((tmp_path / "h" / "report.json").read_text(encoding="utf-8"))
    assert pulled["config"]["smoother"]["halfway_pull"] == 60.0 and pulled["smoother"]["moves"]["proposals"] > 0


def test_smooth_refuses_what_it_cannot_smooth(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    for name, method in (("t", "deform_pfmt"), ("single", "single")):
        code, _, err = run(
            [
                "track",
                tmp_path / "in",
                "--init",
                "circle:16,15,7",
                "-o",
                tmp_path / name,
                "--method",
                method,
                "--set",
                "tracker.n_particles=8",
                "-q",
            ],
            capsys,
        )
        assert code == 0, err
    cases = [
        (tmp_path / "nowhere", "is not a pfseg track output"),
        (tmp_path / "single", "holds no particle history: it was tracked with 'single'"),
    ]
    for track_out, message in cases:
        code, _, err = run(["smooth", track_out, "-o", tmp_path / "x"], capsys)
        assert code == 2 and err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "x", "--trajectories", "0"], capsys)
    assert code == 2 and "--trajectories" in err
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "x", "--moves", "-1"], capsys)
    assert code == 2 and "--moves" in err
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "x", "--halfway-pull", "-3"], capsys)
    assert code == 2 and "--halfway-pull" in err
    # a smooth output is not a track output
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "s", "-R", "5", "-q"], capsys)
    assert code == 0, err
    code, _, err = run(["smooth", tmp_path / "s", "-o", tmp_path / "x"], capsys)
    assert code == 2 and "is a smooth output" in err
    # the input frames are gone
    (tmp_path / "in").rename(tmp_path / "moved")
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "x"], capsys)
    assert code == 2 and "input frames" in err and "are gone" in err
    assert not (tmp_path / "x").exists()


def test_sysid_on_a_mask_folder_and_on_a_track_output(tmp_path, capsys, disk_seq):
    from .sysid.test_sysid import star_masks

    masks = star_masks(30, 4, 0.5, seed=2)
    (tmp_path / "m").mkdir()
    for t, m in enumerate(masks):
        skio.imsave(tmp_path / "m" / f"mask_{t}.png", (m * 255).astype(np.uint8), check_contrast=False)
    code, out, err = run(["sysid", tmp_path / "m", "-o", tmp_path / "s", "--window", "10"], capsys)
    assert code == 0, err
    assert out.startswith("K = ")
    doc = json.loads((tmp_path / "s" / "sysid.json").read_text())
    for key in ("M", "f_min", "K", "residual", "signal", "psd", "ar", "translation", "windows", "changes"):
        assert key in doc
    assert abs(doc["K"] - 8) <= 2 and doc["source"]["kind"] == "mask folder" and doc["window"] == 10
    assert doc["ar"][0]["power"] >= doc["ar"][-1]["power"] and set(doc["psd"]) == {"freq", "power"}
    assert (tmp_path / "s" / "psd.png").stat().st_size > 1000 and (tmp_path / "s" / "k_over_time.png").is_file()
    shapes = doc["shape_models"]
    assert shapes["asm"]["error"] > 0 and shapes["nssa"]["error"] > 0 and "jumps" in shapes["nssa"]
    assert len(shapes["nssa"]["per_frame"]) == 29 and (tmp_path / "s" / "shape_models.png").stat().st_size > 1000
    assert f"(ASM / NSSA {shapes['asm_over_nssa']:.2f})" in out.splitlines()[1]
    # a track output: its masks/
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    code, _, err = run(
        ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "t", "--method", "single", "-q"], capsys
    )
    assert code == 0, err
    code, _, err = run(
        ["sysid", tmp_path / "t", "-o", tmp_path / "s2", "--signal", "complex", "-M", "64", "--model", "asm", "-q"],
        capsys,
    )
    assert code == 0, err
    doc = json.loads((tmp_path / "s2" / "sysid.json").read_text())
    assert doc["source"]["kind"] == "track output" and doc["M"] == 64 and doc["signal"] == "complex"
    assert "asm" in doc["shape_models"] and "nssa" not in doc["shape_models"]


def test_sysid_bad_input_exits_2(tmp_path, capsys):
    (tmp_path / "few").mkdir()
    skio.imsave(tmp_path / "few" / "a.png", np.zeros((8, 8), np.uint8), check_contrast=False)
    (tmp_path / "empty_frame").mkdir()
    for t in range(4):
        m = np.zeros((30, 30), np.uint8)
        if t != 2:
            m[10:20, 10:20] = 255
        skio.imsave(tmp_path / "empty_frame" / f"{t}.png", m, check_contrast=False)
    for source, message in (
        (tmp_path / "nope", "is not a folder"),
        (tmp_path / "few", "at least 3 frames"),
        (tmp_path / "empty_frame", "frame 2 has an empty mask"),
    ):
        code, _, err = run(["sysid", source, "-o", tmp_path / "x"], capsys)
        assert code == 2 and err.startswith("error: ") and message in err, err
    code, _, err = run(["sysid", tmp_path / "empty_frame", "-o", tmp_path / "x", "--residual", "1.5"], capsys)
    assert code == 2 and "--residual" in err


def test_run_pipeline_with_k_auto(tmp_path, capsys, monkeypatch):
    import pfseg.tracking.warm as warm

    asked, real = [], warm.precompile
    monkeypatch.setattr(warm, "precompile", lambda keys, **kw: asked.append(list(keys)) or real(keys, **kw))
    frames, truth = moving_disk_sequence(n_frames=8, shape=(48, 56), noise=0.05)
    write_volume(tmp_path / "in.nii.gz", frames)
    code, out, err = run(
        [
            "run",
            tmp_path / "in.nii.gz",
            "-c",
            SAMPLE.parent / "configs" / "pipeline.yaml",
            "--init",
            "circle:16,15,7",
            "-o",
            tmp_path / "r",
            "--set",
            "tracker.n_particles=8",
            "--set",
            "smoother.trajectories=10",
        ],
        capsys,
    )
    assert code == 0, err
    assert "first pass measured K" in out
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    st = report["stages"]
    assert set(st) == {"first_pass", "track", "smooth", "sysid"} and report["stage"] == "run"
    # a run that smooths compiles the smoother's kernels with the tracker's (both passes ask)
    assert len(asked) == 2 and all(keys[-1] == "smoother" for keys in asked), asked
    assert st["sysid"]["shape_models"]["nssa"] > 0 and "nssa_jumps" in st["sysid"]["shape_models"]
    assert st["track"]["K"] == st["first_pass"]["K_used"] == max(3, min(256, st["first_pass"]["K_measured"]))
    for sub in ("track", "smooth", "sysid", "first_pass/track", "first_pass/sysid"):
        assert (tmp_path / "r" / sub).is_dir(), sub
    track_report = json.loads((tmp_path / "r" / "track" / "report.json").read_text())
    assert track_report["config"]["tracker"]["K"] == st["track"]["K"]
    check_outputs(tmp_path / "r" / "smooth", 8)
    assert (tmp_path / "r" / "sysid" / "sysid.json").is_file()
    assert not list(tmp_path.glob(".r.partial-*"))


def test_run_pipeline_stages_and_refusals(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    code, _, err = run(
        [
            "run",
            tmp_path / "in",
            "-o",
            tmp_path / "r",
            "--init",
            "circle:16,15,7",
            "--set",
            "tracker.method=single",
            "--set",
            "pipeline.smooth=false",
            "--set",
            "pipeline.sysid_source=track",
            "-q",
        ],
        capsys,
    )
    assert code == 0, err
    assert set(json.loads((tmp_path / "r" / "report.json").read_text())["stages"]) == {"track", "sysid"}
    refusals = [
        ([], "needs the first contour"),
        (["--init", "circle:16,15,7", "--set", "tracker.method=single"], "pipeline.smooth: true needs a particle"),
        (["--init", "circle:16,15,7", "--set", "pipeline.smooth=false"], "sysid_source: smooth needs"),
        (
            ["--init", "circle:16,15,7", "--set", "tracker.K=auto", "--set", "tracker.method=affine_pfmt"],
            "tracker.K: auto needs",
        ),
        (
            ["--init", "circle:16,15,7", "--set", "energy.illumination=field", "--set", "smoother.moves=2"],
            "set smoother.moves: 0",
        ),
    ]
    for extra, message in refusals:
        code, _, err = run(["run", tmp_path / "in", "-o", tmp_path / "x", *extra], capsys)
        assert code == 2 and message in err and err.startswith("error: "), err
    assert not (tmp_path / "x").exists()
    code, _, err = run(
        ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "x", "--set", "tracker.K=auto"], capsys
    )
    assert code == 2 and "tracker.K: auto is for pfseg run" in err


def test_batch_of_20_with_2_broken_cases_then_resumed(tmp_path, capsys):
    frames, truth = moving_disk_sequence(n_frames=4, shape=(36, 40), noise=0.05)
    write_png_folder(tmp_path / "data" / "seq", frames)
    rows = ["input,init,id,set"]
    for k in range(20):
        if k == 5:
            rows.append('data/missing,"circle:16,15,7",broken_input,')  # the input does not exist
        elif k == 12:
            rows.append('data/seq,"circle:500,500,3",broken_init,')  # the circle lies outside the frame
        else:
            rows.append(f'data/seq,"circle:16,15,7",case{k:02d},tracker.n_particles=4;output.overview_frames=2')
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    code, out, err = run(
        ["batch", tmp_path / "m.csv", "-o", tmp_path / "out", "--set", "tracker.method=single"], capsys
    )
    assert code == 1, err
    import csv

    table = list(csv.DictReader((tmp_path / "out" / "batch.csv").read_text().splitlines()))
    assert [r["status"] for r in table].count("ok") == 18
    failed = {r["id"]: r["reason"] for r in table if r["status"] == "failed"}
    assert set(failed) == {"broken_input", "broken_init"}
    assert "does not exist" in failed["broken_input"] and failed["broken_init"].startswith("error:")
    for r in table:
        if r["status"] == "ok":
            check_outputs(tmp_path / "out" / r["id"], 4)
            assert int(r["frames"]) == 4 and r["seconds"]
    doc = json.loads((tmp_path / "out" / "batch.json").read_text())
    assert doc["counts"] == {"ok": 18, "skipped": 0, "failed": 2, "not run": 0}
    index = (tmp_path / "out" / "index.html").read_text()  # a row per case, a link to each tracked case's page
    assert index.count('/report.html">report</a>') == 18 and "broken_init" in index
    stamp = (tmp_path / "out" / "case00" / "report.json").stat().st_mtime_ns
    # again: no work for the 18, the 2 retried (and still failing)
    code, out, err = run(
        ["batch", tmp_path / "m.csv", "-o", tmp_path / "out", "--set", "tracker.method=single"], capsys
    )
    assert code == 1 and "0 tracked, 18 already complete, 2 failed" in out
    assert (tmp_path / "out" / "case00" / "report.json").stat().st_mtime_ns == stamp
    # a changed config redoes the case; --only runs one case
    code, out, _ = run(
        [
            "batch",
            tmp_path / "m.csv",
            "-o",
            tmp_path / "out",
            "--only",
            "0",
            "--set",
            "tracker.method=single",
            "--set",
            "levelset.iterations=7",
        ],
        capsys,
    )
    assert code == 0 and "1 tracked" in out
    assert (tmp_path / "out" / "case00" / "report.json").stat().st_mtime_ns != stamp
    code, _, err = run(["batch", tmp_path / "m.csv", "-o", tmp_path / "out", "--only", "20"], capsys)
    assert code == 2 and "cases 0..19" in err


def test_batch_yaml_manifest_with_two_jobs(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "seq", frames)
    (tmp_path / "m.yaml").write_text(
        "- {input: seq, init: 'circle:16,15,7', id: a}\n"
        "- {input: seq, init: 'circle:16,15,7', id: b, set: {tracker.method: single}}\n"
    )
    code, out, err = run(
        ["batch", tmp_path / "m.yaml", "-o", tmp_path / "out", "--jobs", "2", "--set", "tracker.n_particles=4"], capsys
    )
    assert code == 0, err
    doc = json.loads((tmp_path / "out" / "batch.json").read_text())
    assert [c["status"] for c in doc["cases"]] == ["ok", "ok"]
    assert json.loads((tmp_path / "out" / "b" / "report.json").read_text())["method"] == "single"
    for text, message in (
        ("[1, 2]\n", "expected a mapping"),
        ("- {input: seq}\n", "needs both input and init"),
        ("- {input: seq, init: auto, colour: red}\n", "unknown field"),
        ("{}\n", "expected a list"),
    ):
        (tmp_path / "bad.yaml").write_text(text)
        code, _, err = run(["batch", tmp_path / "bad.yaml", "-o", tmp_path / "o2"], capsys)
        assert code == 2 and message in err, err


def _long_volume(tmp_path, n_frames=150):  # long enough to still be tracking seconds after the start
    frames, truth = moving_disk_sequence(n_frames=n_frames, shape=(96, 96), noise=0.05, dr=0.3, dc=0.4, radius=12)
    write_volume(tmp_path / "long.nii.gz", frames)
    return tmp_path / "long.nii.gz"


def _default_sigint():
    import signal

    # a job started in the background by a non-interactive shell inherits SIGINT ignored, and Python then
    # (rightly) keeps ignoring it: give the child the default, as a terminal's Ctrl-C would find it
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class _Terminal:
    """A ``pfseg`` child whose stderr is a pseudo-terminal, so it draws its progress bar as for a person.

    The bar is the child's own word that it is tracking: tests wait for it
    instead of sleeping, so a slow start-up (a loaded machine, a cold
    compile cache) cannot make a signal arrive before the run it is meant to
    stop.
    """

    def __init__(self, args):
        import fcntl
        import os
        import pty
        import struct
        import termios
        import threading

        self.master, slave = pty.openpty()
        # a new pty is 0 x 0 characters, where the progress bar draws nothing: give it a terminal's size
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
        exe = Path(sys.executable).with_name("pfseg")
        self.proc = subprocess.Popen(
            [str(exe), *map(str, args)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=slave,
            preexec_fn=_default_sigint,
        )
        os.close(slave)
        self.text, self._lock = "", threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        import os

        while True:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:  # the child closed its side
                break
            if not chunk:
                break
            with self._lock:
                self.text += chunk.decode(errors="replace")

    def wait_for_frames(self, done, total, timeout=None):
        """Block until the progress bar shows at least ``done`` of ``total`` frames (False if it never does)."""
        import re
        import time

        deadline = time.monotonic() + (STARTUP_TIMEOUT if timeout is None else timeout)
        while time.monotonic() < deadline and self.proc.poll() is None:
            with self._lock:
                counts = [int(n) for n in re.findall(rf"(\d+)/{total}\b", self.text)]
            if counts and max(counts) >= done:
                return True
            time.sleep(0.02)
        return False

    def finish(self, timeout):
        """Wait for the child to exit; its stderr lines as last drawn (progress-bar redraws dropped)."""
        import os

        self.proc.wait(timeout=timeout)
        self._reader.join(timeout=5)
        os.close(self.master)
        lines = [line.rsplit("\r", 1)[-1].strip() for line in self.text.replace("\r\n", "\n").split("\n")]
        return [line for line in lines if line]


# how long a child may take to start tracking (imports, compile cache, reading): generous, it is only waited for
STARTUP_TIMEOUT = 120.0
# how long a signalled run may take to stop: 0.1-0.3 s on an idle 2-core machine; the margin is for a loaded
# one (the frame's running particles finish, the temporary folder is removed, the interpreter exits)
STOP_DEADLINE = 3.0


@pytest.mark.parametrize("sig, status", [("SIGTERM", 143), ("SIGINT", 130)])
def test_signals_stop_promptly_and_leave_nothing(tmp_path, sig, status):
    import signal
    import time

    vol = _long_volume(tmp_path)
    child = _Terminal(["track", vol, "--init", "circle:16,15,10", "-o", tmp_path / "out"])
    assert child.wait_for_frames(2, 150), child.text  # tracking: past start-up and its first frames
    t0 = time.perf_counter()
    child.proc.send_signal(getattr(signal, sig))
    lines = child.finish(timeout=30)
    assert time.perf_counter() - t0 < STOP_DEADLINE
    assert child.proc.returncode == status, lines
    assert lines[-1] == f"error: {'terminated' if sig == 'SIGTERM' else 'interrupted'}; no output was written"
    assert not any("Traceback" in line for line in lines)
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out.partial-*"))


@pytest.mark.parametrize("sig, status", [("SIGTERM", 143), ("SIGINT", 130)])
def test_signals_during_start_up_give_one_line(sig, status):
    """A signal before tracking starts (imports, compiling) ends the same way: one line, no traceback."""
    import signal
    import time

    exe = Path(sys.executable).with_name("pfseg")
    proc = subprocess.Popen(
        [str(exe), "config", "show"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    time.sleep(0.3)  # any moment of start-up will do: the interpreter is starting or importing
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    if proc.returncode == 0:  # a very fast machine had finished already
        return
    # before the interpreter installs any handler the signal itself ends it (-N); after, the one line
    assert proc.returncode in (status, -getattr(signal, sig)), err
    assert "Traceback" not in err
    if proc.returncode == status:
        assert err.strip().splitlines() == [
            f"error: {'terminated' if sig == 'SIGTERM' else 'interrupted'}; no output was written"
        ]


def test_killed_run_then_rerun_with_overwrite_is_complete(tmp_path, capsys):
    import signal

    vol = _long_volume(tmp_path, 120)
    child = _Terminal(["track", vol, "--init", "circle:16,15,10", "-o", tmp_path / "out"])
    assert child.wait_for_frames(2, 120), child.text
    child.proc.send_signal(signal.SIGKILL)
    child.finish(timeout=30)
    # a temporary folder a killed run may leave (here made by hand, with a pid no process has)
    stale = tmp_path / ".out.partial-999999999-abc"
    (stale / "masks").mkdir(parents=True)
    (stale / "report.json").write_text("{}")
    assert not (tmp_path / "out" / "report.json").exists()  # nothing that looks complete
    rerun = ["track", vol, "--init", "circle:16,15,10", "-o", tmp_path / "out", "--overwrite", "-q"]
    code, _, err = run([*rerun, "--set", "tracker.n_particles=8"], capsys)  # what is checked is the folder
    assert code == 0, err
    check_outputs(tmp_path / "out", 120)
    assert not stale.exists() and not list(tmp_path.glob(".out.partial-*"))


def test_object_leaving_the_image_ends_lost_with_a_warning(tmp_path, capsys):
    frames, _ = moving_disk_sequence(n_frames=12, shape=(40, 48), noise=0.05, dr=0.0, dc=5.0)
    write_png_folder(tmp_path / "in", frames)
    code, out, err = run(
        [
            "track",
            tmp_path / "in",
            "--init",
            "circle:16,15,8",
            "-o",
            tmp_path / "out",
            "-q",
            "--set",
            "tracker.n_particles=8",
        ],
        capsys,
    )
    assert code == 0 and out == ""
    assert err.strip().splitlines()[0].startswith("warning: region lost (empty mask) in 3 frame(s): 9, 10, 11")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "lost" and report["lost_frames"] == [9, 10, 11]
    masks, _ = read_masks(tmp_path / "out")
    assert not masks[9:].any() and masks[:8].any(axis=(1, 2)).all()
    # an object that shrinks to nothing ends the same way
    rr, cc = np.mgrid[:40, :40]
    shrinking = np.array([0.2 + 0.6 * ((rr - 20) ** 2 + (cc - 20) ** 2 <= max(0, 10 - 2 * t) ** 2) for t in range(8)])
    write_png_folder(tmp_path / "shrink", shrinking)
    code, _, err = run(
        [
            "track",
            tmp_path / "shrink",
            "--init",
            "circle:20,20,10",
            "-o",
            tmp_path / "o2",
            "-q",
            "--set",
            "tracker.n_particles=8",
        ],
        capsys,
    )
    report = json.loads((tmp_path / "o2" / "report.json").read_text())
    assert code == 0 and "warning: region lost" in err and report["status"] == "lost"
    assert report["lost_frames"] == list(range(report["lost_frames"][0], 8))  # once lost, every later frame is empty


def test_a_splitting_object_and_degenerate_frames(tmp_path, capsys):
    rr, cc = np.mgrid[:40, :60]
    frames = []
    for t in range(8):  # two disks joined by a bar that thins away: the region splits in two
        neck = max(0.0, 4 - t)
        m = ((rr - 20) ** 2 + (cc - 15) ** 2 <= 64) | ((rr - 20) ** 2 + (cc - 45) ** 2 <= 64)
        m |= (np.abs(rr - 20) < neck) & (cc > 15) & (cc < 45)
        frames.append(np.clip(0.2 + 0.6 * m + np.random.default_rng(t).normal(0, 0.03, m.shape), 0, 1))
    write_png_folder(tmp_path / "split", np.array(frames))
    code, _, err = run(
        ["track", tmp_path / "split", "--init", "box:6,16,54,24", "-o", tmp_path / "o1", "-q", "--method", "single"],
        capsys,
    )
    assert code == 0, err
    report = json.loads((tmp_path / "o1" / "report.json").read_text())
    assert report["frames"][0]["components"] == 1 and report["frames"][-1]["components"] == 2
    for name, seq in (
        ("constant", np.full((5, 30, 30), 0.5)),
        ("zero", np.zeros((5, 30, 30))),
        ("saturated", np.ones((5, 30, 30))),
    ):
        write_png_folder(tmp_path / name, seq)
        code, _, err = run(
            [
                "track",
                tmp_path / name,
                "--init",
                "circle:15,15,5",
                "-o",
                tmp_path / f"o_{name}",
                "-q",
                "--set",
                "tracker.n_particles=8",
            ],
            capsys,
        )
        assert code == 0 and "Traceback" not in err and "internal error" not in err, err
        assert json.loads((tmp_path / f"o_{name}" / "report.json").read_text())["status"] in ("complete", "lost")


@pytest.mark.parametrize("limit", [[], ["--case-timeout", "600"]], ids=["pool", "case processes"])
def test_sigterm_stops_a_batch_and_its_workers(tmp_path, limit):
    """With a time limit each case runs in a process of its own: those too are stopped."""
    import signal
    import time

    vol = _long_volume(tmp_path, 150)
    (tmp_path / "m.csv").write_text("input,init\n" + "".join(f'{vol.name},"circle:16,15,10"\n' for _ in range(4)))
    exe = Path(sys.executable).with_name("pfseg")
    proc = subprocess.Popen(
        [str(exe), "batch", str(tmp_path / "m.csv"), "-o", str(tmp_path / "out"), "--jobs", "2", *limit],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    # the workers exist (spawned): from then on the main process owns them and must stop them
    deadline = time.monotonic() + STARTUP_TIMEOUT
    workers = []
    while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
        workers = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert proc.poll() is None and len(workers) >= 2, proc.communicate()
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and time.perf_counter() - t0 < 2 * STOP_DEADLINE, err
    assert "error: terminated" in err

    def alive(pid):
        try:
            return Path(f"/proc/{pid}/stat").read_text().split()[2] not in ("Z", "X")
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + STOP_DEADLINE
    while [w for w in workers if alive(w)] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if alive(w)]  # no worker process lives on


def test_a_track_with_illumination_fields_plots_them(tmp_path, capsys):
    from .tracking.test_illumination_tracking import shade_to_light

    frames, truth = shade_to_light(n_frames=5)
    write_png_folder(tmp_path / "in", frames)
    args = ["track", tmp_path / "in", "--init", "circle:20,32,9", "-o", tmp_path / "out", "--set"]
    code, _, err = run(args + ["energy.illumination=field", "--set", "tracker.n_particles=8"], capsys)
    assert code == 0, err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["outputs"]["illumination"] == "illumination.png"
    assert (tmp_path / "out" / "illumination.png").stat().st_size > 5000
    assert all(len(f["illumination"]) == 12 for f in report["frames"])
    # the smoother's moves re-evaluate the image, which they cannot without the fitted fields: one error line
    code, _, err = run(["smooth", tmp_path / "out", "-o", tmp_path / "s", "--moves", "2"], capsys)
    assert code == 2 and err.startswith("error: ") and "smoother.moves: 0" in err and len(err.splitlines()) == 1
    code, _, err = run(["smooth", tmp_path / "out", "-o", tmp_path / "s", "-R", "4", "-q"], capsys)
    assert code == 0, err  # backward simulation alone (the default) smooths it
    # without fields there is no such plot
    code, _, err = run(["track", tmp_path / "in", "--init", "circle:20,32,9", "-o", tmp_path / "plain"], capsys)
    assert code == 0 and not (tmp_path / "plain" / "illumination.png").exists()


def test_a_constant_sequence_with_illumination_fields_is_tracked_without_nan(tmp_path, capsys):
    write_png_folder(tmp_path / "in", np.zeros((3, 30, 40)))
    args = ["track", tmp_path / "in", "--init", "circle:20,15,6", "-o", tmp_path / "out"]
    code, _, err = run(args + ["--set", "energy.illumination=field", "--set", "tracker.n_particles=4"], capsys)
    assert code == 0, err


def test_compile_compiles_every_method_and_the_smoother(capsys):
    code, out, err = run(["compile"], capsys)
    assert code == 0, err
    from pfseg.config import load_config
    from pfseg.stages import warm_ups
    from pfseg.tracking import TRACKERS

    names = warm_ups(load_config())
    assert {n.split("/")[0] for n in names} == {*TRACKERS, "smoother"}
    for name in names:  # and "in parallel" first when the cache was new to them
        assert re.search(rf"^{name}\s+\d+\.\d s$", out, re.M), out
    assert "cached for every later run" in out


def test_a_slow_warm_up_says_it_is_compiling(monkeypatch):
    """The notice comes from a timer during the warm-up; a warm-up that ends first cancels it."""
    import threading

    import pfseg.tracking.warm as warm
    from pfseg.config import load_config
    from pfseg.tracking import TRACKERS

    told, fired = [], threading.Event()

    def notice(message):
        told.append(message)
        fired.set()

    # a warm-up that lasts until the notice has come (as a first run's compile does)
    monkeypatch.setattr(warm, "COMPILE_NOTICE_S", 0.0)
    with monkeypatch.context() as m:
        m.setattr(warm, "warm_run", lambda cls, config: fired.wait(60))
        warm.warm_up(TRACKERS["single"], load_config(), notice)
    assert told == [warm.COMPILE_NOTICE]
    told.clear()
    monkeypatch.setattr(warm, "COMPILE_NOTICE_S", 600.0)
    warm.warm_up(TRACKERS["single"], load_config(), told.append)
    assert told == []


def test_run_on_a_streamed_folder_is_the_run_on_it_held(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    common = ["run", tmp_path / "in", "--init", "circle:16,15,7", "--set", "tracker.n_particles=8", "-q"]
    assert run([*common, "-o", tmp_path / "held"], capsys)[0] == 0
    code, _, err = run([*common, "--set", "input.stream_above_mb=0", "-o", tmp_path / "streamed"], capsys)
    assert code == 0, err
    for stage in ("track", "smooth"):
        assert np.array_equal(read_masks(tmp_path / "held" / stage)[0], read_masks(tmp_path / "streamed" / stage)[0])
    # how frames are read is not part of what a run is: a batch's resume rule sees the same case
    from pfseg.config import load_config
    from pfseg.reports import config_hash

    streamed_config = load_config(overrides=["input.stream_above_mb=0"])
    assert config_hash(streamed_config, tmp_path / "in", "x", 0) == config_hash(load_config(), tmp_path / "in", "x", 0)


def test_a_broken_file_in_a_streamed_folder_is_a_clean_error(tmp_path, capsys, disk_seq):
    frames, _ = disk_seq
    write_png_folder(tmp_path / "in", frames)
    (tmp_path / "in" / "4.png").write_bytes(b"not a png")
    code, _, err = run(
        [
            "track",
            tmp_path / "in",
            "--init",
            "circle:16,15,7",
            "--set",
            "input.stream_above_mb=0",
            "-o",
            tmp_path / "o",
        ],
        capsys,
    )
    assert code == 2 and err.startswith("error: ") and "4.png" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_a_command_group_alone_prints_its_help(capsys):
    """`pfseg` and `pfseg config` with no command: the help, whole, on stderr (exit 2), not squeezed on one line."""
    for argv in ([], ["config"]):
        code, out, err = run(argv, capsys)
        assert code == 2 and out == "" and err.startswith("Usage: pfseg") and "\nCommands:\n" in err


@pytest.mark.parametrize("kind, status", [("terminated", 143), ("interrupted", 130)])
def test_a_signal_wrapped_by_an_import_still_ends_in_one_line(monkeypatch, capsys, kind, status):
    """A signal raised inside a dataclass's ``__set_name__`` during import reaches us as a RuntimeError."""
    import signal

    import pfseg.cli
    from pfseg import entry
    from pfseg.signals import Terminated, caused_by

    def wrapped(argv):
        try:
            raise Terminated() if kind == "terminated" else KeyboardInterrupt()
        except BaseException as exc:
            raise RuntimeError("Error calling __set_name__ on 'Field' instance") from exc

    previous = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(pfseg.cli, "main", wrapped)
    try:
        with pytest.raises(SystemExit) as exc:
            entry.main([])
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert exc.value.code == status and capsys.readouterr().err == f"error: {kind}; no output was written\n"
    assert not caused_by(RuntimeError("other"), KeyboardInterrupt)


def test_the_command_line_loads_without_numba():
    """`pfseg --help` and a usage error do not wait for the kernels: the registries load when a command runs."""
    import subprocess
    import sys

    code = (
        "import sys; import pfseg.cli; print(sorted(m for m in ('numba', 'SimpleITK', 'skimage') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
