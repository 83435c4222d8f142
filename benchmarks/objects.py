"""Several objects in one run against each object tracked alone, on real anatomy with independent truth.

Cases:

- ``touching_pairs``: two disks of one intensity that touch in every frame
  and move together, both in view throughout (ranges in ``TOUCHING``), a
  new sequence per seed;
- ``lookalike_pairs``: kind (e) of the robust benchmark (``make bench-robust``)
  as two objects, the object and its look-alike of the same intensity that
  touches or overlaps it for up to 5 frames, each drawn on the first frame where it is whole; a
  new sequence per seed, from the held-out seeds 1000 on;
- real anatomy (``sample_data/``, made by ``sample_data/make_sample_data.py``):
- ``ventricles_lr_axial``: the Colin27 left and right lateral ventricles as
  labels 1 and 2 (the reference masks split at the midline), both drawn on
  the first slice;
- ``basal_ganglia_l_axial`` / ``_coronal``: the AAL left putamen (1),
  caudate (2) and thalamus (3) in one crop of the Colin27 T1, the slices
  where any of them covers ``MIN_TRUTH_PX`` pixels, each drawn on the slice
  where it is largest (three different key frames).

Per case and seed (the tracker's seed; for the synthetic case also the
sequence), with pfseg's defaults: every object tracked alone (its own key
frames, the same seed), the joint run (``init.coupling: outside``, the
default: each object's frames show what the others hold as background,
and a pixel two claim is settled) and the joint run with ``settle`` (the
settling alone).  The table gives per object the mean
per-frame Dice over the slices where its truth covers ``MIN_TRUTH_PX``
pixels (mean and worst over seeds), the pixels claimed by two objects,
and the tracking time of the joint run over the single runs added up,
timed in the same process.  ``--cli`` also times whole ``pfseg track``
commands (reading, compiling check, tracking, writing) for one seed.

    python -m benchmarks.objects --seeds 0-9 --cli --markdown benchmarks/objects.md
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .anatomy import MIN_TRUTH_PX, SAMPLE
from .markdown import emit

CASES = ("touching_pairs", "lookalike_pairs", "ventricles_lr_axial", "basal_ganglia_l_axial", "basal_ganglia_l_coronal")
SYNTHETIC = ("touching_pairs", "lookalike_pairs")
# the touching pairs' ranges: frames, frame rows and columns, radii, contrast, noise std, gap between the disks
TOUCHING = {"n_frames": (12, 20), "rows": (64, 96), "cols": (80, 120), "radius": (8.0, 16.0),
            "contrast": (0.3, 0.6), "noise": (0.03, 0.08), "gap": (-2.0, 1.0)}  # fmt: skip
# the synthetic case draws a new sequence per seed from these (the robust benchmark's held-out seeds)
SYNTHETIC_SEEDS = 1000
# an object counts as whole in a frame where it covers this share of its largest area
WHOLE_SHARE = 0.9
RUNS = ("single", "outside", "settle")


@dataclass
class LabelledCase:
    name: str
    source: Path  # the volume pfseg reads
    axis: str
    frames: np.ndarray  # (T, M, N) in [0, 1] as pfseg reads them
    truth: np.ndarray  # (T, M, N) label values
    keys: dict  # {value: {frame: mask}}
    names: dict  # {value: name}
    lo: int  # first slice of the volume the case holds


def _names(path: Path) -> dict:
    from pfseg.labels import read_label_names

    return {v: n for v, (n, _) in read_label_names(path).items()}


def lookalike_pair(seed: int) -> LabelledCase:
    """Kind (e) of the robust benchmark as two objects: the object (1) and its same-intensity look-alike (2),
    which touch or overlap for up to 5 frames; each drawn on the first frame where it is whole.  Sequence seed 1000 + ``seed``."""
    from .kinds import KIND_INDEX, look_alike_pair

    rng = np.random.default_rng([KIND_INDEX["e"], SYNTHETIC_SEEDS + seed])
    frames, truth, others, _ = look_alike_pair(rng)
    labels = np.where(truth, 1, np.where(others, 2, 0)).astype(np.int64)
    keys = {}
    for v in (1, 2):  # drawn on the first frame where it is whole (the look-alike may enter later)
        area = (labels == v).sum(axis=(1, 2))
        k = int(np.argmax(area >= WHOLE_SHARE * area.max()))
        keys[v] = {k: labels[k] == v}
    return LabelledCase("lookalike_pairs", Path(""), "z", frames.astype(np.float32), labels, keys,
                        {1: "object", 2: "look_alike"}, 0)  # fmt: skip


def touching_pair(seed: int) -> LabelledCase:
    """Two disks of one intensity that touch (or overlap by up to 2 px) in every frame and drift and turn
    together, both in view throughout, drawn on the first frame; ranges in ``TOUCHING``, sequence seed
    1000 + ``seed``."""
    from .generators import disk

    rng = np.random.default_rng([len(CASES), SYNTHETIC_SEEDS + seed])
    n = int(rng.integers(TOUCHING["n_frames"][0], TOUCHING["n_frames"][1] + 1))
    shape = tuple(int(rng.integers(TOUCHING[k][0], TOUCHING[k][1] + 1)) for k in ("rows", "cols"))
    r1, r2, contrast, noise, gap = (rng.uniform(*TOUCHING[k]) for k in ("radius", "radius", "contrast", "noise", "gap"))
    centre = np.array(shape, float) / 2 + rng.uniform(-3, 3, 2)
    drift, angle, turn = rng.uniform(-0.8, 0.8, 2), rng.uniform(0, 2 * np.pi), rng.uniform(-0.06, 0.06)
    labels = np.zeros((n, *shape), np.int64)
    for t in range(n):
        a = angle + turn * t
        offset = 0.5 * (r1 + r2 + gap) * np.array([np.sin(a), np.cos(a)])
        one = disk(shape, centre + drift * t - offset, r1)
        labels[t][disk(shape, centre + drift * t + offset, r2)] = 2
        labels[t][one] = 1
    frames = 0.5 - contrast / 2 + contrast * (labels > 0) + rng.normal(0, noise, labels.shape)
    keys = {v: {0: labels[0] == v} for v in (1, 2)}
    return LabelledCase("touching_pairs", Path(""), "z", np.clip(frames, 0, 1).astype(np.float32), labels, keys,
                        {1: "first", 2: "second"}, 0)  # fmt: skip


def labelled_case(name: str, seed: int = 0) -> LabelledCase:
    """A case of ``CASES``; ``seed`` picks the synthetic case's sequence (the real cases are one each)."""
    import SimpleITK as sitk

    from pfseg.io.readers import read_sequence
    from pfseg.io.volumes import volume_frames

    if name == "lookalike_pairs":
        return lookalike_pair(seed)
    if name == "touching_pairs":
        return touching_pair(seed)
    if name == "ventricles_lr_axial":
        source, truth_path, axis = (
            SAMPLE / "colin27_ventricles.nii.gz",
            SAMPLE / "colin27_ventricles_lr_reference.nii.gz",
            "z",
        )
        names = _names(SAMPLE / "colin27_ventricles_lr_labels.txt")
    elif name.startswith("basal_ganglia_l_"):
        source, truth_path = (
            SAMPLE / "atlas" / "basal_ganglia_l.nii.gz",
            SAMPLE / "atlas" / "basal_ganglia_l_truth.nii.gz",
        )
        axis = {"axial": "z", "coronal": "y"}[name.rsplit("_", 1)[1]]
        names = _names(SAMPLE / "atlas" / "basal_ganglia_l_labels.txt")
    else:
        raise ValueError(f"unknown case {name!r}; expected one of {', '.join(CASES)}")
    frames = np.asarray(read_sequence(source, axis=axis).frames)
    truth = volume_frames(sitk.ReadImage(str(truth_path)), axis, truth_path.name)[0].astype(np.int64)
    values = sorted(names)
    present = np.stack([(truth == v).sum(axis=(1, 2)) >= MIN_TRUTH_PX for v in values]).any(axis=0)
    lo, hi = (
        (0, len(truth))
        if name.startswith("ventricles")
        else (int(np.argmax(present)), len(present) - int(np.argmax(present[::-1])))
    )
    frames, truth = frames[lo:hi], truth[lo:hi]
    keys = {}
    for v in values:
        k = 0 if name.startswith("ventricles") else int(np.argmax((truth == v).sum(axis=(1, 2))))
        keys[v] = {k: truth[k] == v}
    return LabelledCase(name, source, axis, frames, truth, keys, names, lo)


def track(case: LabelledCase, run: str, seed: int):
    """({value: (T, M, N) bool}, tracking seconds) of one run of the case."""
    from pfseg.config import load_config
    from pfseg.tracking import TRACKERS, run_schedule
    from pfseg.tracking.joint import run_joint

    config = load_config(overrides=[f"init.coupling={'outside' if run == 'single' else run}"])
    cls = TRACKERS[config.tracker.method]
    values = sorted(case.keys)
    trackers = [cls(config, np.random.default_rng(seed)) for _ in values]
    t0 = time.perf_counter()
    try:
        if run == "single":
            results = [run_schedule(tr, case.frames, case.keys[v]) for tr, v in zip(trackers, values)]
        else:
            keys = [case.keys[v] for v in values]
            results = run_joint(trackers, case.frames, keys, config.init.coupling, config.energy.stats_band)
    finally:
        for tr in trackers:
            tr.close()
    seconds = time.perf_counter() - t0
    return {v: r.masks for v, r in zip(values, results)}, seconds


def object_dice(case: LabelledCase, value: int, masks) -> float:
    from pfseg.metrics import dice

    frames = [t for t in range(len(case.truth)) if (case.truth[t] == value).sum() >= MIN_TRUTH_PX]
    return float(np.mean([dice(masks[t], case.truth[t] == value) for t in frames]))


def overlap_px(masks: dict) -> int:
    """Pixels (over all frames) that two or more objects' masks claim."""
    return int((np.sum([m.astype(np.int32) for m in masks.values()], axis=0) > 1).sum())


def measure(cases, seeds):
    rows = {}
    for name in cases:
        for seed in seeds:
            case = labelled_case(name, seed)
            for run in RUNS:
                masks, seconds = track(case, run, seed)
                row = rows.setdefault((name, run), {"dice": {v: [] for v in case.keys}, "overlap": [], "seconds": []})
                for v in case.keys:
                    row["dice"][v].append(object_dice(case, v, masks[v]))
                row["overlap"].append(overlap_px(masks))
                row["seconds"].append(seconds)
                print(f"{name} seed {seed} {run}: " + ", ".join(f"{case.names[v]} {row['dice'][v][-1]:.4f}" for v in case.keys)
                      + f"; overlap {row['overlap'][-1]} px; {seconds:.1f} s", file=sys.stderr, flush=True)  # fmt: skip
        rows[(name, "names")] = case.names
    return rows


def table(rows, cases, seeds) -> str:
    lines = [
        f"Seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), pfseg's defaults; Dice: mean per-frame Dice of each object over "
        f"the slices where its truth covers >= {MIN_TRUTH_PX} px, mean over seeds (worst seed); `- single`: the "
        "mean difference from each object tracked alone; overlap: pixels two objects claim, summed over frames "
        "and seeds; time: tracking time over the single runs added up, same process.",
        "",
        "| case | object | single | joint, `outside` (default) | - single | joint, `settle` | - single |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in cases:
        names = rows[(name, "names")]
        for v, label in names.items():
            s, j, o = (np.array(rows[(name, r)]["dice"][v]) for r in RUNS)
            lines.append(
                f"| {name} | {label} | {s.mean():.4f} ({s.min():.4f}) | {j.mean():.4f} ({j.min():.4f}) | "
                f"{(j - s).mean():+.4f} | {o.mean():.4f} ({o.min():.4f}) | {(o - s).mean():+.4f} |"
            )
    lines += ["", "| case | overlap px: single / outside / settle | time outside / singles | time settle / singles |",
              "|---|---|---|---|"]  # fmt: skip
    for name in cases:
        single, outside, settle = (rows[(name, r)] for r in RUNS)
        t = sum(single["seconds"])
        lines.append(
            f"| {name} | {sum(single['overlap'])} / {sum(outside['overlap'])} / {sum(settle['overlap'])} | "
            f"{sum(outside['seconds']) / t:.2f}x | {sum(settle['seconds']) / t:.2f}x |"
        )
    return "\n".join(lines) + "\n"


def cli_times(cases) -> str:
    """Wall time of whole ``pfseg track`` commands: the joint run against one run per object, one seed."""
    import SimpleITK as sitk

    lines = ["", "Whole `pfseg track` commands, wall time (one seed): the joint run against one command per object.", "",
             "| case | joint | singles added up | ratio |", "|---|---|---|---|"]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for name in [c for c in cases if c not in SYNTHETIC]:  # the real cases, read from their files
            case = labelled_case(name)
            src = Path(tmp) / f"{name}_frames.nii.gz"
            grid = _sub_volume(case, sitk.ReadImage(str(case.source)), src)
            inits = {}
            for v in [*case.keys, 0]:  # 0: every object
                vol = np.zeros(case.truth.shape, np.uint8)
                for w, keys in case.keys.items():
                    if v in (0, w):
                        for k, m in keys.items():
                            vol[k][m] = w
                inits[v] = _volume(vol, case, grid, Path(tmp) / f"{name}_{v}.nii.gz")
            joint = _timed(src, inits[0], case.axis, Path(tmp) / f"{name}_joint")
            singles = sum(_timed(src, inits[v], case.axis, Path(tmp) / f"{name}_{v}") for v in case.keys)
            lines.append(f"| {name} | {joint:.1f} s | {singles:.1f} s | {joint / singles:.2f}x |")
    return "\n".join(lines) + "\n"


def _sub_volume(case, ref, path):
    """The slices of the case as a volume of their own (geometry kept), written to ``path``."""
    import SimpleITK as sitk

    from pfseg.io.readers import AXES

    sl = [slice(None)] * 3
    sl[AXES[case.axis]] = slice(case.lo, case.lo + len(case.truth))
    idx = [0, 0, 0]
    idx[2 - AXES[case.axis]] = case.lo  # SimpleITK indexes (x, y, z), the array (z, y, x)
    out = sitk.GetImageFromArray(sitk.GetArrayFromImage(ref)[tuple(sl)])
    out.SetSpacing(ref.GetSpacing())
    out.SetDirection(ref.GetDirection())
    out.SetOrigin(ref.TransformIndexToPhysicalPoint(idx))
    sitk.WriteImage(out, str(path))
    return out


def _volume(frames_vol, case, grid, path):
    """(T, M, N) labels of the case's frames as a label volume on ``grid``, written to ``path``."""
    import SimpleITK as sitk

    from pfseg.io.readers import AXES

    out = sitk.GetImageFromArray(np.ascontiguousarray(np.moveaxis(frames_vol, 0, AXES[case.axis])))
    out.CopyInformation(grid)
    sitk.WriteImage(out, str(path))
    return path


def _timed(source, init, axis, out) -> float:
    t0 = time.perf_counter()
    pfseg = str(Path(sys.executable).parent / "pfseg")
    cmd = [pfseg, "track", str(source), "--axis", axis, "--init", str(init), "-o", str(out), "-q"]
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def _seeds(text: str) -> list:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--seeds", default="0-9", help="first-last")
    ap.add_argument("--cli", action="store_true", help="also time whole pfseg track commands (one seed)")
    ap.add_argument("--markdown", type=Path, default=None)
    args = ap.parse_args(argv)
    cases, seeds = args.cases.split(","), _seeds(args.seeds)
    text = table(measure(cases, seeds), cases, seeds)
    if args.cli:
        text += cli_times(cases)
    emit(text, args.markdown)


if __name__ == "__main__":
    main()
