"""Does a change leave every result as it was?  The sample runs written twice and compared file by file.

A refactor must change no result.  This runs ``pfseg`` on the sample data
as a user would (track, smooth and sysid on a folder; run; one object and
two; ``tracker.K: auto``; css, the three illumination fits, the other
methods; outlines on every few slices of one structure and of three) into a folder, and compares two such folders:
every mask and probability image and mask volume pixel for pixel, every
particle array, the label files, and every number and string of every
report (timings, the command line, the versions, the config hash and the
output folders' own paths left out). A version-1 labelled report is read as version 2
shapes it (:func:`pfseg.io.outputs.upgraded`), so a schema bump alone is
not a difference.

    python -m benchmarks.same_outputs write /tmp/before      # at the old commit
    python -m benchmarks.same_outputs write /tmp/after       # at the new one
    python -m benchmarks.same_outputs compare /tmp/before /tmp/after

Run each ``write`` with a fresh ``NUMBA_CACHE_DIR`` when kernels changed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_data"
VENTRICLES = SAMPLE / "colin27_ventricles.nii.gz"
ONE = ["--init", str(SAMPLE / "colin27_ventricles_init.png")]
TWO = ["--init", str(SAMPLE / "colin27_ventricles_lr_init.png"), "--labels",
       str(SAMPLE / "colin27_ventricles_lr_labels.txt")]  # fmt: skip
MRI = ["-c", str(ROOT / "configs" / "mri.yaml")]
# report keys that differ between two runs of the same code (config_hash names the init's path, which lies in the
# output folder for the bridged runs; the resolved config itself is compared)
UNSTABLE = {
    "timings", "seconds", "command", "pfseg_version", "schema_version", "track_phases", "report_html", "config_hash",
}  # fmt: skip


def runs(out: Path) -> list[list[str]]:
    """The pfseg command lines (after ``pfseg``) whose outputs are compared."""
    o = str(out)
    v = str(VENTRICLES)
    return [
        ["track", v, *ONE, *MRI, "-o", f"{o}/t1"],
        ["smooth", f"{o}/t1", "-o", f"{o}/s1"],
        ["sysid", f"{o}/t1", "-o", f"{o}/y1"],
        ["track", v, *TWO, *MRI, "-o", f"{o}/t2"],
        ["smooth", f"{o}/t2", "-o", f"{o}/s2"],
        ["sysid", f"{o}/t2", "-o", f"{o}/y2"],
        ["run", v, *ONE, *MRI, "-o", f"{o}/r1", "--set", "smoother.moves=1", "--set", "smoother.trajectories=20"],
        ["run", v, *TWO, *MRI, "-o", f"{o}/r2"],
        ["run", str(SAMPLE / "synthetic" / "frames"), "--init", "circle:32,32,10", "-o", f"{o}/r3",
         "--set", "tracker.K=auto"],
        *variants(out),
        *bridged(out),
    ]  # fmt: skip


# the tracker's other paths, each on the synthetic frames: the proposals, the illumination fits, the methods
VARIANTS = {
    "css": ["--set", "tracker.proposal=css"],
    "lit_frame": ["--set", "energy.illumination=field"],
    "lit_particle": ["--set", "energy.illumination=field", "--set", "energy.illumination_fit=particle"],
    "lit_sampled": ["--set", "energy.illumination=field", "--set", "energy.illumination_fit=sampled"],
    "affine": ["--method", "affine_pfmt"],
    "condensation": ["--method", "condensation"],
    "single": ["--method", "single"],
    "map_forward": ["--set", "tracker.estimate=map", "--set", "tracker.motion=fixed",
                    "--set", "energy.occlusion=none", "--set", "energy.evidence=full"],
}  # fmt: skip


def variants(out: Path) -> list[list[str]]:
    frames = str(SAMPLE / "synthetic" / "frames")
    return [["track", frames, "--init", "circle:32,32,10", "-o", f"{out}/v_{name}", *extra]
            for name, extra in VARIANTS.items()]  # fmt: skip


# outlines on every few slices (the bridges between them): one structure, and three objects of a label volume
BRIDGED = {"caudate_l": 5, "basal_ganglia_l": 6}


def bridged(out: Path) -> list[list[str]]:
    atlas = SAMPLE / "atlas"
    return [["track", str(atlas / f"{name}.nii.gz"), "--init", str(out / f"keys_{name}.nii.gz"), "-o", f"{out}/b_{name}"]
            for name in BRIDGED]  # fmt: skip


def write_keys(out: Path) -> None:
    """Each BRIDGED structure's truth kept on every k-th slice it covers: the outlines a user would draw."""
    import SimpleITK as sitk

    for name, k in BRIDGED.items():
        truth = sitk.ReadImage(str(SAMPLE / "atlas" / f"{name}_truth.nii.gz"))
        labels = sitk.GetArrayFromImage(truth)
        seen = np.flatnonzero(labels.any(axis=(1, 2)))
        keep = np.zeros(len(labels), bool)
        keep[seen[::k]] = True
        keys = sitk.GetImageFromArray(np.where(keep[:, None, None], labels, 0).astype(labels.dtype))
        keys.CopyInformation(truth)
        sitk.WriteImage(keys, str(out / f"keys_{name}.nii.gz"))


def write(out: Path) -> None:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    write_keys(out)
    for args in runs(out):
        cli = [sys.executable, "-c", "import sys; from pfseg.entry import main; sys.exit(main())"]
        subprocess.run([*cli, *args, "-q"], check=True, stderr=subprocess.DEVNULL)


def _json_diff(a, b, where: str, roots: tuple, bad: list) -> None:
    if isinstance(a, dict):
        if not isinstance(b, dict):
            bad.append(f"{where}: a dict became {type(b).__name__}")
            return
        for key in a:
            if key in UNSTABLE:
                continue
            if key not in b:
                bad.append(f"{where}.{key}: gone")
            else:
                _json_diff(a[key], b[key], f"{where}.{key}", roots, bad)
    elif isinstance(a, list):
        if not isinstance(b, list) or len(a) != len(b):
            bad.append(f"{where}: a list of {len(a)} became {b if not isinstance(b, list) else len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _json_diff(x, y, f"{where}[{i}]", roots, bad)
    elif isinstance(a, str) and isinstance(b, str):
        if a.replace(roots[0], "OUT") != b.replace(roots[1], "OUT"):
            bad.append(f"{where}: {a!r} -> {b!r}")
    elif a != b:
        bad.append(f"{where}: {a!r} -> {b!r}")


def _arrays(path: Path) -> dict:
    if path.name.endswith((".nii.gz", ".nrrd", ".mha")):
        import SimpleITK as sitk

        return {"": sitk.GetArrayFromImage(sitk.ReadImage(str(path)))}
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    from skimage import io as skio

    return {"": skio.imread(path)}


def compare(a: Path, b: Path) -> list[str]:
    """Every difference between two written folders (an empty list: the same results)."""
    from pfseg.io.outputs import upgraded

    bad: list[str] = []
    for f in sorted(p for p in a.rglob("*") if p.is_file()):
        rel = f.relative_to(a)
        g = b / rel
        if not g.exists():
            bad.append(f"{rel}: missing")
        elif f.suffix == ".json":
            doc = json.loads(f.read_text(encoding="utf-8"))
            if f.name == "report.json" and doc.get("schema_version") == 1 and doc.get("labels"):
                doc = upgraded(doc)
            _json_diff(doc, json.loads(g.read_text(encoding="utf-8")), str(rel), (str(a), str(b)), bad)
        elif f.suffix in (".txt", ".ctbl"):
            if f.read_text(encoding="utf-8") != g.read_text(encoding="utf-8"):
                bad.append(f"{rel}: text differs")
        elif "masks" in rel.parts or "probability" in rel.parts or f.suffix == ".npz" or ".nii" in f.name:
            x, y = _arrays(f), _arrays(g)
            bad += [f"{rel}:{k} differs" for k in x if k not in y or not np.array_equal(x[k], y[k])]
    return bad


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("write").add_argument("out", type=Path)
    both = sub.add_parser("compare")
    both.add_argument("a", type=Path)
    both.add_argument("b", type=Path)
    args = parser.parse_args(argv)
    if args.what == "write":
        write(args.out)
        return 0
    bad = compare(args.a, args.b)
    n = sum(1 for p in args.a.rglob("*") if p.is_file())
    print(f"{n} files compared; {len(bad)} difference(s)")
    for line in bad[:80]:
        print(" ", line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
