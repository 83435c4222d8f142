"""Several objects end to end: labelled --init, the labelled outputs, and smooth, sysid, run and batch on them."""

import json
import shutil

import numpy as np
import pytest
import SimpleITK as sitk
from skimage import io as skio

from pfseg.io.html_report import page  # noqa: F401  (the page is checked through its file)
from pfseg.labels import read_label_names

from .helpers import dice, disk, write_volume
from .test_cli import run

FAST = ["--set", "tracker.n_particles=8", "--set", "smoother.trajectories=8"]
GEOMETRY = {"spacing": (0.8, 0.9, 2.5), "origin": (10.0, -20.0, 5.0), "direction": (0, 1, 0, 1, 0, 0, 0, 0, -1.0)}


def two_objects(n_frames=6, shape=(44, 60), seed=0):
    """A bright disk and a darker ellipse-ish disk that drift apart; (frames, truth labels 3 and 7)."""
    rng = np.random.default_rng(seed)
    labels = np.zeros((n_frames, *shape), np.uint8)
    for t in range(n_frames):
        labels[t][disk(shape, 22, 18 - 0.5 * t, 9)] = 3
        labels[t][disk(shape, 22, 40 + 0.5 * t, 8)] = 7
    frames = 0.2 + 0.6 * (labels == 3) + 0.45 * (labels == 7) + rng.normal(0, 0.04, labels.shape)
    return np.clip(frames, 0, 1), labels


def write_labelled(folder):
    frames, truth = two_objects()
    write_volume(folder / "v.nii.gz", (frames * 1000).astype(np.int16), **GEOMETRY)
    init = np.zeros_like(truth)
    init[0][truth[0] == 3] = 3
    init[4][truth[4] == 7] = 7  # each object drawn on its own slice
    write_volume(folder / "init.nii.gz", init, **GEOMETRY)
    (folder / "names.txt").write_text("3 liver\n7 spleen\n", encoding="utf-8")
    return folder, truth


@pytest.fixture
def labelled(tmp_path):
    return write_labelled(tmp_path)


@pytest.fixture(scope="module")
def labelled_tracked(tmp_path_factory):
    """The two objects tracked once (no names: label_3, label_7) in ``t``; a test copies what it changes."""
    from pfseg.cli import main

    folder, truth = write_labelled(tmp_path_factory.mktemp("labelled"))
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in ["track", folder / "v.nii.gz", "--init", folder / "init.nii.gz", "-o", folder / "t",
                               "-q", *FAST]])  # fmt: skip
    assert exc.value.code == 0
    return folder, truth


@pytest.fixture
def labelled_track(labelled_tracked, tmp_path):
    """A copy of the tracked output in this test's own folder: ``tmp_path / "t"``, the input beside it."""
    folder, truth = labelled_tracked
    shutil.copytree(folder / "t", tmp_path / "t")
    return tmp_path, truth


def test_track_writes_a_label_volume_viewers_open(labelled, capsys):
    tmp, truth = labelled
    out = tmp / "o"
    code, stdout, err = run(["track", tmp / "v.nii.gz", "--init", tmp / "init.nii.gz", "--labels", tmp / "names.txt",
                             "-o", out, *FAST], capsys)  # fmt: skip
    assert code == 0, err
    assert "2 objects (liver, spleen)" in stdout
    vol, src = sitk.ReadImage(str(out / "mask.nii.gz")), sitk.ReadImage(str(tmp / "v.nii.gz"))
    assert vol.GetPixelID() == sitk.sitkUInt8
    for get in ("GetSize", "GetSpacing", "GetOrigin", "GetDirection"):
        assert np.allclose(getattr(vol, get)(), getattr(src, get)())
    arr = sitk.GetArrayFromImage(vol)
    assert set(np.unique(arr)) == {0, 3, 7}
    for v in (3, 7):
        assert min(dice(arr[t] == v, truth[t] == v) for t in range(len(truth))) > 0.85
    pngs = np.stack([skio.imread(out / "masks" / f"{t:04d}.png") for t in range(len(truth))])
    assert np.array_equal(pngs, arr)
    assert read_label_names(out / "labels.txt") == {3: ("liver", (255, 0, 0)), 7: ("spleen", (0, 255, 0))}
    assert read_label_names(out / "labels.ctbl") == {3: ("liver", (255, 0, 0)), 7: ("spleen", (0, 255, 0))}
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert [e["name"] for e in report["labels"]] == ["liver", "spleen"]
    assert [e["key_frames"] for e in report["labels"]] == [[0], [4]]
    assert report["init"]["key_frames"] == [0, 4] and len(report["frames"]) == len(truth)
    for e in report["labels"]:  # each object's own complete output
        sub = out / e["folder"]
        own = json.loads((sub / "report.json").read_text(encoding="utf-8"))
        assert own["label"]["value"] == e["value"] and (sub / "contours.json").is_file()
        assert set(np.unique(skio.imread(sub / "masks" / "0000.png"))) <= {0, 255}
        one = sitk.GetArrayFromImage(sitk.ReadImage(str(sub / "mask.nii.gz")))
        assert np.array_equal(one > 0, arr == e["value"])
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'href="./labels/3_liver/report.html"' in html and 'href="./labels/7_spleen/report.html"' in html


def test_smooth_and_sysid_take_a_labelled_track(labelled_track, capsys):
    tmp, truth = labelled_track
    code, stdout, err = run(["smooth", tmp / "t", "-o", tmp / "s", "--trajectories", "8"], capsys)
    assert code == 0, err
    assert "2 objects (label_3, label_7)" in stdout
    arr = sitk.GetArrayFromImage(sitk.ReadImage(str(tmp / "s" / "mask.nii.gz")))
    assert set(np.unique(arr)) == {0, 3, 7}
    report = json.loads((tmp / "s" / "report.json").read_text(encoding="utf-8"))
    assert report["stage"] == "smooth" and len(report["labels"]) == 2
    assert all(0.8 < e["mean_dice_tracked_vs_smoothed"] <= 1 for e in report["labels"])
    for e in report["labels"]:
        assert (tmp / "s" / e["folder"] / "report.json").is_file()
    code, stdout, err = run(["sysid", tmp / "s", "-o", tmp / "y"], capsys)
    assert code == 0, err
    doc = json.loads((tmp / "y" / "sysid.json").read_text(encoding="utf-8"))
    assert [e["value"] for e in doc["labels"]] == [3, 7] and all(e["K"] >= 1 for e in doc["labels"])
    for e in doc["labels"]:
        assert (tmp / "y" / e["folder"] / "sysid.json").is_file() and (tmp / "y" / e["folder"] / "psd.png").is_file()
    assert "label_3 K = " in stdout


def test_run_and_batch_take_a_labelled_init(labelled, capsys):
    tmp, truth = labelled
    code, stdout, err = run(["run", tmp / "v.nii.gz", "--init", tmp / "init.nii.gz", "-o", tmp / "r", *FAST], capsys)
    assert code == 0, err
    report = json.loads((tmp / "r" / "report.json").read_text(encoding="utf-8"))
    assert set(report["stages"]) == {"track", "smooth", "sysid"} and len(report["labels"]) == 2
    for stage in ("track", "smooth"):
        arr = sitk.GetArrayFromImage(sitk.ReadImage(str(tmp / "r" / stage / "mask.nii.gz")))
        assert set(np.unique(arr)) == {0, 3, 7}
    assert 'href="./smooth/labels/3_label_3/report.html"' in (tmp / "r" / "report.html").read_text(encoding="utf-8")
    manifest = tmp / "m.csv"
    manifest.write_text(f"input,init,labels\n{tmp / 'v.nii.gz'},{tmp / 'init.nii.gz'},names.txt\n", encoding="utf-8")
    code, _, err = run(["batch", manifest, "-o", tmp / "b", *FAST], capsys)
    assert code == 0, err
    rows = json.loads((tmp / "b" / "batch.json").read_text(encoding="utf-8"))["cases"]
    assert rows[0]["status"] == "ok" and rows[0]["frames"] == len(truth)
    case = tmp / "b" / rows[0]["output"]
    assert read_label_names(case / "labels.txt")[3][0] == "liver" and (case / "labels" / "7_spleen").is_dir()
    code, _, err = run(["batch", manifest, "-o", tmp / "b", *FAST], capsys)
    rows = json.loads((tmp / "b" / "batch.json").read_text(encoding="utf-8"))["cases"]
    assert code == 0 and rows[0]["status"] == "skipped"


def test_union_keeps_one_object(labelled, capsys):
    tmp, truth = labelled
    code, _, err = run(["track", tmp / "v.nii.gz", "--init", tmp / "init.nii.gz", "-o", tmp / "u",
                        "--set", "init.labels=union", *FAST], capsys)  # fmt: skip
    assert code == 0, err
    report = json.loads((tmp / "u" / "report.json").read_text(encoding="utf-8"))
    assert len(report["labels"]) == 1 and report["init"]["key_frames"] == [0, 4]
    assert set(np.unique(skio.imread(tmp / "u" / "masks" / "0000.png"))) <= {0, 255}


def test_an_antialiased_mask_is_refused_with_the_way_out(tmp_path, capsys):
    frames, truth = two_objects(n_frames=3)
    write_volume(tmp_path / "v.nii.gz", (frames * 1000).astype(np.int16))
    mask = (truth[0] > 0).astype(np.uint8) * 255
    mask[20, 5:12] = [1, 2, 3, 200, 201, 202, 203]  # a few pixels of edge shades
    skio.imsave(tmp_path / "m.png", mask, check_contrast=False)
    code, _, err = run(["track", tmp_path / "v.nii.gz", "--init", tmp_path / "m.png", "-o", tmp_path / "o"], capsys)
    assert code == 2
    (line,) = [x for x in err.splitlines() if x.startswith("error:")]
    assert "init.labels: union" in line


def test_bad_labels_file_exits_2(labelled, capsys):
    tmp, _ = labelled
    (tmp / "bad.txt").write_text("liver 3\n", encoding="utf-8")
    code, _, err = run(["track", tmp / "v.nii.gz", "--init", tmp / "init.nii.gz", "--labels", tmp / "bad.txt",
                        "-o", tmp / "o"], capsys)  # fmt: skip
    assert code == 2 and "line 1" in err and not (tmp / "o").exists()


def test_smoothed_objects_never_cut_a_key_outline():
    from pfseg.objects import disjoint

    a = np.zeros((2, 6, 6), bool)
    a[:, 1:4, 1:4] = True
    b = np.zeros_like(a)
    b[:, 2:5, 2:5] = True
    full = [np.where(m, 255, 0).astype(np.uint8) for m in (a, b)]
    first, second = disjoint([a, b], full, key_frames=[[], [0]])
    assert np.array_equal(second[0], b[0]) and not (first[0] & second[0]).any()  # b's key outline kept whole
    assert np.array_equal(first[1], a[1]) and not (first[1] & second[1]).any()  # a tie elsewhere: the first


def test_several_objects_reads_a_large_label_volume(tmp_path):
    from pfseg.init import several_objects

    vol = np.zeros((40, 128, 128), np.float32)
    vol[3, 10:20, 10:20], vol[5, 40:50, 40:50] = 1, 2
    write_volume(tmp_path / "l.nii.gz", vol)
    assert several_objects(str(tmp_path / "l.nii.gz")) and not several_objects(str(tmp_path / "l.nii.gz"), "union")


def test_objects_outlined_on_two_slices_each_are_bridged_and_kept_disjoint(tmp_path, capsys):
    frames, truth = two_objects(n_frames=7)
    write_volume(tmp_path / "v.nii.gz", (frames * 1000).astype(np.int16), **GEOMETRY)
    init = np.zeros_like(truth)
    init[[0, 6]] = truth[[0, 6]]  # both objects drawn on the first and the last slice
    write_volume(tmp_path / "init.nii.gz", init, **GEOMETRY)
    out = tmp_path / "o"
    code, _, err = run(["track", tmp_path / "v.nii.gz", "--init", tmp_path / "init.nii.gz", "-o", out, *FAST], capsys)
    assert code == 0, err
    arr = sitk.GetArrayFromImage(sitk.ReadImage(str(out / "mask.nii.gz")))
    for v in (3, 7):
        assert min(dice(arr[t] == v, truth[t] == v) for t in range(len(truth))) > 0.85
    report = json.loads((out / "labels" / "3_label_3" / "report.json").read_text(encoding="utf-8"))
    assert [f.get("bridge") for f in report["frames"]][1:6] == [[0, 6]] * 5


def test_k_auto_measures_each_objects_own_k(labelled, capsys):
    tmp, _ = labelled
    out = tmp / "r"
    code, _, err = run(["run", tmp / "v.nii.gz", "--init", tmp / "init.nii.gz", "-o", out, "--set", "tracker.K=auto",
                        "--set", "pipeline.smooth=false", "--set", "pipeline.sysid_source=track", "--set", "pipeline.first_pass_K=4",
                        *FAST], capsys)  # fmt: skip
    assert code == 0, err
    first = json.loads((out / "report.json").read_text(encoding="utf-8"))["stages"]["first_pass"]
    assert [e["value"] for e in first["labels"]] == [3, 7] and first["K_used"] is None  # several: per object
    for e in first["labels"]:
        own = json.loads((out / "track" / e["folder"] / "report.json").read_text(encoding="utf-8"))
        assert own["config"]["tracker"]["K"] == e["K_used"] >= 3  # each object tracked with its own K
        assert (out / "first_pass" / "sysid" / e["folder"] / "sysid.json").is_file()


def test_smoother_moves_apply_to_each_object(labelled_track, capsys):
    tmp, _ = labelled_track
    code, _, err = run(["smooth", tmp / "t", "-o", tmp / "s", "--trajectories", "8", "--moves", "1"], capsys)
    assert code == 0, err
    report = json.loads((tmp / "s" / "report.json").read_text(encoding="utf-8"))
    assert not report["warnings"]
    for e in report["labels"]:
        own = json.loads((tmp / "s" / e["folder"] / "report.json").read_text(encoding="utf-8"))
        assert own["smoother"]["moves"]["sweeps"] == 1 and own["smoother"]["moves"]["proposals"] > 0
    arr = sitk.GetArrayFromImage(sitk.ReadImage(str(tmp / "s" / "mask.nii.gz")))
    assert set(np.unique(arr)) == {0, 3, 7}  # still one label per pixel


def test_a_version_1_labelled_output_is_still_read(labelled_track, capsys):
    tmp, _ = labelled_track
    path = tmp / "t" / "report.json"
    report = json.loads(path.read_text(encoding="utf-8"))
    for f in report["frames"]:  # as version 1 wrote it: each object's area by name, no total
        f["area_px"] = f.pop("area_px_by_label")
    path.write_text(json.dumps({**report, "schema_version": 1}), encoding="utf-8")
    code, stdout, err = run(["smooth", tmp / "t", "-o", tmp / "s", "--trajectories", "8"], capsys)
    assert code == 0, err
    assert "2 objects" in stdout
    code, _, err = run(["sysid", tmp / "t", "-o", tmp / "y"], capsys)
    assert code == 0, err
    assert len(json.loads((tmp / "y" / "sysid.json").read_text(encoding="utf-8"))["labels"]) == 2


def test_a_newer_report_is_refused_with_the_way_out(labelled_track, capsys):
    tmp, _ = labelled_track
    path = tmp / "t" / "report.json"
    path.write_text(json.dumps({**json.loads(path.read_text(encoding="utf-8")), "schema_version": 99}))
    code, _, err = run(["smooth", tmp / "t", "-o", tmp / "s"], capsys)
    assert code == 2 and "schema_version 99" in err and "upgrade pfseg" in err


def test_painted_frames_are_what_the_outside_coupling_shows():
    from pfseg.objects import PaintedFrames
    from pfseg.tracking.joint import outside_painted

    rng = np.random.default_rng(0)
    frames = rng.random((3, 20, 24))
    own = np.zeros((3, 20, 24), bool)
    own[:, 4:10, 4:10] = True
    other = np.zeros_like(own)
    other[:2, 4:10, 12:18] = True
    seen = PaintedFrames(frames, own, own | other, band=3.0)
    assert len(seen) == 3
    for t in range(2):  # the other object's pixels filled with this one's outside intensity
        assert np.array_equal(seen[t], outside_painted(frames[t], other[t], own[t], 3.0))
        assert not np.array_equal(seen[t], frames[t])
    assert np.array_equal(seen[2], frames[2])  # no other object there: the frame as read


def test_a_version_1_one_object_output_is_still_read(labelled, capsys):
    tmp, _ = labelled
    code, _, err = run(["track", tmp / "v.nii.gz", "--init", tmp / "init.nii.gz", "-o", tmp / "t",
                        "--set", "init.labels=union", *FAST], capsys)  # fmt: skip
    assert code == 0, err
    path = tmp / "t" / "report.json"
    report = json.loads(path.read_text(encoding="utf-8"))
    del report["labels"]  # version 1 listed no objects for one
    path.write_text(json.dumps({**report, "schema_version": 1}), encoding="utf-8")
    code, _, err = run(["smooth", tmp / "t", "-o", tmp / "s", "--trajectories", "8"], capsys)
    assert code == 0, err
    smoothed = json.loads((tmp / "s" / "report.json").read_text(encoding="utf-8"))
    assert smoothed["schema_version"] == 2 and [e["folder"] for e in smoothed["labels"]] == ["."]


def test_one_objects_own_folder_is_smoothed_and_identified_alone(labelled_track, capsys):
    tmp, _ = labelled_track
    sub = tmp / "t" / "labels" / "3_label_3"
    code, _, err = run(["smooth", sub, "-o", tmp / "s", "--trajectories", "8"], capsys)
    assert code == 0, err
    report = json.loads((tmp / "s" / "report.json").read_text(encoding="utf-8"))
    assert [(e["value"], e["folder"]) for e in report["labels"]] == [(3, ".")]
    code, _, err = run(["sysid", sub, "-o", tmp / "y"], capsys)
    assert code == 0, err


@pytest.mark.parametrize(
    "labels",
    [None, "x", [], [{"value": "abc", "name": "a", "colour": [1, 2, 3]}], [{"value": 3, "name": "a"}],
     [{"value": 3, "name": "a", "colour": [1, 2, 3], "folder": "../../etc"}]],
)  # fmt: skip
def test_a_report_whose_objects_are_garbled_is_refused_in_one_line(labelled_track, capsys, labels):
    tmp, _ = labelled_track
    path = tmp / "t" / "report.json"
    report = json.loads(path.read_text(encoding="utf-8"))
    path.write_text(json.dumps({**report, "labels": labels}), encoding="utf-8")
    for command in (["smooth", tmp / "t", "-o", tmp / "s"], ["sysid", tmp / "t", "-o", tmp / "y"]):
        code, _, err = run(command, capsys)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and "labels" in lines[0], err


def test_a_run_folder_given_to_smooth_names_its_track_folder(tmp_path):
    from pfseg.errors import PfsegError
    from pfseg.inputs import load_track

    (tmp_path / "report.json").write_text(json.dumps({"schema_version": 2, "stage": "run", "labels": [
        {"value": 255, "name": "object", "colour": [255, 0, 0], "folder": "."}]}))  # fmt: skip
    with pytest.raises(PfsegError, match="is a pfseg run output; give its track/ folder"):
        load_track(tmp_path)
