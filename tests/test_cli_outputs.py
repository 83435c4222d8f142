"""Through the command line: no command deletes what it reads, and a batch writes only into its own folder."""

import json

import numpy as np
import pytest

from pfseg.io.writers import umasked

from .helpers import dice, disk, moving_disk_sequence, write_png_folder, write_volume
from .test_cli import run

TRACK = ["--init", "circle:16,15,7", "--method", "single", "-q"]


@pytest.fixture
def tracked(tmp_path, capsys):
    frames, _ = moving_disk_sequence(n_frames=5, shape=(40, 48), noise=0.05)
    write_png_folder(tmp_path / "data" / "in", frames)
    code, _, err = run(["track", tmp_path / "data" / "in", "-o", tmp_path / "t", "-q", "--init", "circle:16,15,7"],
                       capsys)  # fmt: skip
    assert code == 0, err
    return tmp_path


@pytest.mark.parametrize("where", ["in", "data"])
def test_track_refuses_to_overwrite_its_own_input(tracked, capsys, where):
    before = sorted((tracked / "data" / "in").iterdir())
    out = tracked / "data" / "in" if where == "in" else tracked / "data"
    code, _, err = run(["track", tracked / "data" / "in", "-o", out, "--overwrite", *TRACK], capsys)
    assert code == 2 and err.startswith("error: output folder") and "holds the input" in err
    assert len(err.strip().splitlines()) == 1 and sorted((tracked / "data" / "in").iterdir()) == before


def test_track_refuses_to_overwrite_its_init_mask(tracked, capsys):
    (tracked / "m").mkdir()
    (tracked / "m" / "init.png").write_bytes((tracked / "t" / "masks" / "0000.png").read_bytes())
    code, _, err = run(["track", tracked / "data" / "in", "--init", tracked / "m" / "init.png", "-o", tracked / "m",
                        "--overwrite", "-q"], capsys)  # fmt: skip
    assert code == 2 and "holds the input" in err and (tracked / "m" / "init.png").exists()


@pytest.mark.parametrize("command", ["smooth", "sysid"])
def test_smooth_and_sysid_refuse_to_replace_the_track_they_read(tracked, capsys, command):
    code, _, err = run([command, tracked / "t", "-o", tracked / "t", "--overwrite", "-q"], capsys)
    assert code == 2 and "holds the input" in err and (tracked / "t" / "particles.npz").exists()


def test_run_refuses_to_overwrite_its_input(tracked, capsys):
    code, _, err = run(["run", tracked / "data" / "in", "--init", "circle:16,15,7", "-o", tracked / "data",
                        "--overwrite", "-q"], capsys)  # fmt: skip
    assert code == 2 and "holds the input" in err and (tracked / "data" / "in").is_dir()


def test_batch_writes_only_into_an_empty_folder_or_its_own(tracked, capsys):
    manifest = tracked / "m.csv"
    manifest.write_text(f'input,init\n{tracked / "data" / "in"},"circle:16,15,7"\n', encoding="utf-8")
    code, _, err = run(["batch", manifest, "-o", tracked / "t", "-q"], capsys)  # a track output
    assert code == 2 and "holds no earlier batch" in err and not (tracked / "t" / ".status").exists()
    code, _, err = run(["batch", manifest, "-o", tracked / "b", "-q", "--set", "tracker.method=single"], capsys)
    assert code == 0, err
    code, _, err = run(["batch", manifest, "-o", tracked / "b", "-q", "--set", "tracker.method=single"], capsys)
    assert code == 0, err  # resumed into its own folder
    for name in ("batch.csv", "batch.json", "index.html", ".status/0.json"):  # as open() makes them, not 0600
        assert (tracked / "b" / name).stat().st_mode & 0o777 == umasked(0o666), name


def test_batch_csv_manifest_errors_say_what_to_change(tmp_path, capsys):
    (tmp_path / "a.csv").write_text("in,circle:16,15,7\n", encoding="utf-8")
    code, _, err = run(["batch", tmp_path / "a.csv", "-o", tmp_path / "b"], capsys)
    assert code == 2 and "the first line must name the columns" in err and not (tmp_path / "b").exists()
    (tmp_path / "c.csv").write_text("input,init\nin,circle:16,15,7\n", encoding="utf-8")
    code, _, err = run(["batch", tmp_path / "c.csv", "-o", tmp_path / "b"], capsys)
    assert code == 2 and 'quote a value that holds commas, e.g. "circle:120,96,15"' in err


def test_smooth_says_what_is_wrong_with_a_damaged_track_output(tracked, capsys):
    import json
    import shutil

    cases = {
        "gone": (lambda t: (t / "particles.npz").unlink(), "particles.npz' is missing"),
        "garbage": (lambda t: (t / "particles.npz").write_bytes(b"garbage"), "not a pfseg particle file"),
        "cut": (lambda t: (t / "particles.npz").write_bytes((t / "particles.npz").read_bytes()[:3000]),
                "not a pfseg particle file"),
        "foreign": (lambda t: (t / "report.json").write_text(json.dumps({"a": 1}), encoding="utf-8"),
                    "is not a pfseg track report (it names no tracking method)"),
    }  # fmt: skip
    for name, (damage, message) in cases.items():
        shutil.copytree(tracked / "t", tracked / name)
        damage(tracked / name)
        code, _, err = run(["smooth", tracked / name, "-o", tracked / f"s_{name}", "-q"], capsys)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, (name, err)


@pytest.mark.parametrize("command", ["track", "run"])
def test_track_and_run_refuse_to_overwrite_their_config_file(tracked, capsys, command):
    (tracked / "c").mkdir()
    (tracked / "c" / "my.yaml").write_text("levelset: {iterations: 5}\n", encoding="utf-8")
    code, _, err = run([command, tracked / "data" / "in", "--init", "circle:16,15,7", "-c", tracked / "c" / "my.yaml",
                        "-o", tracked / "c", "--overwrite", "-q"], capsys)  # fmt: skip
    assert code == 2 and "holds the input" in err and (tracked / "c" / "my.yaml").is_file()


def test_a_spreadsheet_csv_with_a_bom_and_spaced_header_is_read(tracked, capsys):
    manifest = tracked / "excel.csv"
    text = f'input, init\r\n{tracked / "data" / "in"}, "circle:16,15,7"\r\n'
    manifest.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    code, _, err = run(["batch", manifest, "-o", tracked / "b", "-q", "--set", "tracker.method=single"], capsys)
    assert code == 0, err


def test_smooth_of_a_labelled_track_refuses_to_overwrite_the_input(tracked, capsys):
    from skimage import io as skio

    label = (skio.imread(tracked / "t" / "masks" / "0000.png") > 0).astype("uint8")
    label[:, 16:] *= 2  # two objects: the disk's left and right halves
    skio.imsave(tracked / "labels.png", label, check_contrast=False)
    code, _, err = run(["track", tracked / "data" / "in", "--init", tracked / "labels.png", "-o", tracked / "lt",
                        "-q", "--set", "tracker.n_particles=8"], capsys)  # fmt: skip
    assert code == 0, err
    code, _, err = run(["smooth", tracked / "lt", "-o", tracked / "data", "--overwrite", "-q"], capsys)
    assert code == 2 and "holds the input" in err and (tracked / "data" / "in").is_dir()


def test_batch_resume_sees_a_redrawn_init_and_is_the_same_from_any_folder(tracked, capsys, monkeypatch):
    """The init mask is part of what makes a case: redrawn in place, the case is tracked again."""
    from skimage import io as skio

    mask = skio.imread(tracked / "t" / "masks" / "0000.png")
    skio.imsave(tracked / "init.png", mask, check_contrast=False)
    manifest = tracked / "m.yaml"
    manifest.write_text("- {input: data/in, init: init.png}\n", encoding="utf-8")
    argv = ["batch", "m.yaml", "-o", tracked / "b", "--set", "tracker.method=single"]
    monkeypatch.chdir(tracked)
    assert run(argv, capsys)[0] == 0
    monkeypatch.chdir(tracked / "data")  # another folder, the manifest by an absolute path: still complete
    code, out, err = run(["batch", manifest, *argv[2:]], capsys)
    assert code == 0 and "skipped" in out, out + err
    skio.imsave(tracked / "init.png", mask[:, ::-1].copy(), check_contrast=False)  # redrawn in place
    code, out, err = run(["batch", manifest, *argv[2:]], capsys)
    assert code == 0 and ": ok" in out and "0 already complete" in out, out + err


def test_outlines_on_several_slices_track_smooth_and_sysid_where_the_object_ends(tmp_path, capsys):
    """Outlines every 4th slice of a disk the image does not show: bridged, empty beyond, smooth and sysid read it."""
    import SimpleITK as sitk

    shape, rng = (40, 48), np.random.default_rng(2)
    truth = np.stack([disk(shape, 20, 12 + 2 * t, 6 + 0.2 * t) for t in range(13)])
    write_volume(tmp_path / "v.nii.gz", (1000 * (0.5 + rng.normal(0, 0.1, truth.shape))).astype(np.int16))
    init = np.zeros(truth.shape, np.uint8)
    init[[2, 6, 10]] = truth[[2, 6, 10]]
    write_volume(tmp_path / "init.nii.gz", init)
    fast = ["--set", "tracker.n_particles=8"]
    code, out, err = run(["track", tmp_path / "v.nii.gz", "--init", tmp_path / "init.nii.gz", "-o", tmp_path / "t",
                          *fast], capsys)  # fmt: skip
    assert code == 0, err
    assert "image trust 0.0" in out and "4 frame(s) beyond them left empty" in out
    report = json.loads((tmp_path / "t" / "report.json").read_text(encoding="utf-8"))
    assert report["status"] == "complete" and report["lost_frames"] == [] and report["warnings"] == []
    assert report["ended_frames"] == [0, 1, 11, 12] and report["extent"] == [2, 10]
    masks = sitk.GetArrayFromImage(sitk.ReadImage(str(tmp_path / "t" / "mask.nii.gz"))) > 0
    assert min(dice(masks[t], truth[t]) for t in range(2, 11)) > 0.9
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "s", "-R", "8"], capsys)
    assert code == 0 and "warning" not in err, err
    code, _, err = run(["sysid", tmp_path / "t", "-o", tmp_path / "y"], capsys)
    assert code == 0, err
    sysid = json.loads((tmp_path / "y" / "sysid.json").read_text(encoding="utf-8"))
    assert sysid["measured_frames"] == [2, 10] and sysid["frames"] == 9
    assert len(sysid["k_over_time"]) == 13 and all(w["start"] >= 2 for w in sysid["windows"])
