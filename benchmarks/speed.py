"""Speed benchmark: deform_pfmt per frame against scikit-image and SimpleITK level sets, in one run.

    python -m benchmarks.speed [--frames 6] [--memory] [--markdown F]

On low-contrast deforming-blob sequences of 256x256 and 512x512 pixels (the
same object in both, and the object scaled with the frame), and on a hard
sequence at both sizes (contrast / noise 0.7, a large non-affine change
every frame, radius 34 px), and on a wiggly outline (twelve lobes: 3x the
blob's perimeter at its area, 256x256), prints the time
per frame of ``deform_pfmt`` with 64 particles and default settings, split
into its phases, next to scikit-image's ``chan_vese`` (100 iterations),
``morphological_chan_vese`` (100 iterations) and SimpleITK's dense
Chan-Vese and sparse-field geodesic active contour (100 iterations each)
on the same frame, as ratios (each the median over five rounds of the
ratio within a round, where every tool ran once back to back: this
machine's speed swings by a third over minutes), with the ms per particle-step (one
mode-tracking step of one particle) and the narrow-band pixel updates per
second they come to (the truth's perimeter times the band's width, times
particles and steps), so the distance to the machine's floor shows, and
the same tracker with ``levelset.scheme: sparse`` (the sparse field).  Also the cost against the object's
radius (10-120 px on a 512x512 frame: it should grow with the contour's length, not its area), with one
thread against two, against the number of particles, and with ``--memory`` the peak resident memory of ``pfseg track`` on a 200-frame
512x512 volume and on a 1000-frame one (read a slab at a time).  ``make bench-speed`` runs it and writes
the tables to benchmarks/speed.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pfseg.config import load_config
from pfseg.metrics import dice
from pfseg.tracking import TRACKERS, run_schedule, warm_up

from .challenges import star
from .markdown import emit

ITERATIONS = 100
# frames of the long memory run
LONG_FRAMES = 1000
# every time of the other tables is the best of this many runs: the minimum is the least disturbed by whatever
# else the machine does
REPEAT = 3
# rounds of the first table: each times pfseg and every other tool once; its cells are medians over them
ROUNDS = 5


def blob_sequence(size, radius, n_frames, seed=0):
    """Case (a) of the accuracy benchmark at another size: a low-contrast blob that deforms and drifts."""
    rng = np.random.default_rng(seed)
    frames, truth = [], []
    for t in range(n_frames):
        harm = [(2, 0.22 * np.sin(0.45 * t), 0.3 * t), (3, 0.15 * np.sin(0.6 * t + 1.0), 0.5 - 0.2 * t)]
        c = size / 2
        # the drift is 0.03 radius per frame at first and stays bounded, so long sequences keep the object
        m = star(
            (size, size),
            c + 0.05 * radius * np.sin(0.2 * t) * 6,
            c - 0.2 * radius + 0.6 * radius * np.sin(0.05 * t),
            radius,
            harm,
        )
        truth.append(m)
        frames.append(np.clip(np.where(m, 0.52, 0.40) + rng.normal(0, 0.08, m.shape), 0, 1))
    return np.stack(frames), np.stack(truth)


# the hard case: contrast / noise 0.7, a large non-affine change every frame, radius 34 px
HARD_RADIUS = 34
HARD_CNR = 0.7
NOISE = 0.08


def hard_sequence(size, n_frames, radius=HARD_RADIUS, seed=0):
    """A noisy, wiggly blob whose shape changes a lot every frame (three harmonics, fast phases)."""
    rng = np.random.default_rng(seed)
    frames, truth = [], []
    for t in range(n_frames):
        harm = [
            (2, 0.25 * np.sin(0.9 * t), 0.7 * t),
            (3, 0.2 * np.sin(1.1 * t + 1.0), 1.0 - 0.5 * t),
            (4, 0.12 * np.sin(1.3 * t + 2.0), 0.3 * t),
        ]
        m = star((size, size), size / 2 + 2 * np.sin(0.3 * t), size / 2 + 2 * np.cos(0.3 * t), radius, harm)
        truth.append(m)
        frames.append(np.clip(np.where(m, 0.40 + HARD_CNR * NOISE, 0.40) + rng.normal(0, NOISE, m.shape), 0, 1))
    return np.stack(frames), np.stack(truth)


# the wiggly outline: twelve lobes of 0.4 the radius, which at this radius encloses the blob's area (radius 40)
# with 3.1x its perimeter (measured with skimage.measure.perimeter on the frames)
WIGGLY_LOBES = (12, 0.4)
WIGGLY_RADIUS = 38.9


def wiggly_sequence(size, n_frames, radius=WIGGLY_RADIUS, seed=0):
    """The blob's motion and contrast with a wiggly outline: twelve lobes that turn slowly, the blob's two harmonics."""
    rng = np.random.default_rng(seed)
    frames, truth = [], []
    k, a = WIGGLY_LOBES
    for t in range(n_frames):
        harm = [(k, a, 0.05 * t), (2, 0.1 * np.sin(0.45 * t), 0.3 * t)]
        c = size / 2
        m = star((size, size), c + 0.3 * radius * np.sin(0.2 * t), c - 0.2 * radius + 0.6 * radius * np.sin(0.05 * t),
                 radius, harm)  # fmt: skip
        truth.append(m)
        frames.append(np.clip(np.where(m, 0.52, 0.40) + rng.normal(0, 0.08, m.shape), 0, 1))
    return np.stack(frames), np.stack(truth)


def outline_length(truth) -> float:
    """Mean perimeter (pixels) of the truth masks (T, M, N)."""
    from skimage.measure import perimeter

    return float(np.mean([perimeter(m) for m in truth]))


def band_updates_per_second(per_frame, truth, n_particles=64):
    """(ms per particle-step, narrow-band pixel updates per second) of a track at ``per_frame`` seconds.

    A particle-step is one mode-tracking level-set step of one particle; its
    band is the truth's perimeter times the band's full width.
    """
    config = load_config()
    steps = n_particles * config.tracker.mt_iterations
    band = outline_length(truth) * 2 * config.levelset.band_width
    return 1000 * per_frame / steps, steps * band / per_frame


# the main table's sequences by kind: (size, radius, n_frames) -> (frames, truth)
SEQUENCES = {
    "blob": blob_sequence,
    "hard": lambda size, radius, n: hard_sequence(size, n, radius),
    "wiggly": lambda size, radius, n: wiggly_sequence(size, n, radius),
}

# the other level-set scheme, timed next to the default in the same run
SPARSE = ("levelset.scheme=sparse",)

# object radii of the contour-length table, on one frame size
RADII = (10, 20, 40, 80, 120)
RADIUS_FRAME = 512


def radius_table(n_frames, rounds=ROUNDS):
    """Rows of ms per frame against the object's radius on a 512x512 frame, and the linearity ratio.

    Every round tracks each radius once with each scheme, so the ratio of the largest radius's cost per
    100 px of contour to radius 40's is taken within a round (its median is returned, with the rows'
    median times): the cost should follow the contour.
    """
    rows = [
        "| object radius | contour length (px) | ms per frame | ms per 100 px of contour | Dice | "
        "sparse: ms per frame | ms per 100 px | Dice |",
        "|---|---|---|---|---|---|---|---|",
    ]
    configs = {"narrow": load_config(), "sparse": load_config(overrides=list(SPARSE))}
    for config in configs.values():
        warm_up(TRACKERS["deform_pfmt"], config)
    sequences = {radius: blob_sequence(RADIUS_FRAME, radius, n_frames) for radius in RADII}
    lengths = {radius: outline_length(truth[1:]) for radius, (_, truth) in sequences.items()}
    runs = {(r, k): [] for r in RADII for k in configs}
    for _ in range(rounds):
        for radius, (frames, truth) in sequences.items():
            for name, config in configs.items():
                runs[(radius, name)].append(tracked_once(config, frames, truth))
    per = {key: np.array([run[0] for run in value]) for key, value in runs.items()}
    for radius in RADII:
        pf, sp, length = np.median(per[(radius, "narrow")]), np.median(per[(radius, "sparse")]), lengths[radius]
        rows.append(
            f"| {radius} | {length:.0f} | {1000 * pf:.0f} | {100_000 * pf / length:.1f} | "
            f"{runs[(radius, 'narrow')][0][2]:.3f} | {1000 * sp:.0f} | {100_000 * sp / length:.1f} | "
            f"{runs[(radius, 'sparse')][0][2]:.3f} |"
        )
        print(rows[-1], flush=True)
    big = RADII[-1]
    linearity = {
        name: float(np.median((per[(big, name)] / lengths[big]) / (per[(40, name)] / lengths[40]))) for name in configs
    }
    return rows, linearity


def thread_table(cases, n_frames, rounds=ROUNDS):
    """Rows of ms per frame with one thread and with two, and their ratio, for each of the main table's sequences.

    One and two threads alternate, ``rounds`` times each; the times are medians and the scaling the median of
    the ratios within a round.
    """
    rows = ["| frame | object radius | one thread | two threads | scaling |", "|---|---|---|---|---|"]
    one_config = load_config(overrides=["tracker.workers=1"])
    two_config = load_config(overrides=["tracker.workers=2"])
    warm_up(TRACKERS["deform_pfmt"], one_config)
    for kind, size, radius in cases:
        frames, truth = SEQUENCES[kind](size, radius, n_frames)
        pairs = np.array(
            [(tracked_once(one_config, frames, truth)[0], tracked_once(two_config, frames, truth)[0])
             for _ in range(rounds)]
        )  # fmt: skip
        one, two = np.median(pairs, axis=0)
        scaling = float(np.median(pairs[:, 0] / pairs[:, 1]))
        rows.append(f"| {kind} {size}x{size} | {radius:g} | {1000 * one:.0f} ms | {1000 * two:.0f} ms | "
                    f"{scaling:.2f}x |")  # fmt: skip
        print(rows[-1], flush=True)
    return rows


def seconds(fn, repeat=REPEAT):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def time_pfseg(frames, truth, n_particles=64, repeat=REPEAT, overrides=()):
    """Seconds per tracked frame of deform_pfmt (the best of ``repeat`` runs), its phases in that run, and its Dice.

    A tracked frame's time is its filter step's; the key frame's start (distance maps of the outline, the
    key shape, done once per run) is left out, as it is spread over hundreds of frames in a real run.
    ``overrides`` are ``section.key=value`` settings on top of the defaults.
    """
    config = load_config(overrides=[f"tracker.n_particles={n_particles}", *overrides])
    warm_up(TRACKERS["deform_pfmt"], config)
    runs = [tracked_once(config, frames, truth) for _ in range(repeat)]
    return min(runs, key=lambda run: run[0])


def tracked_once(config, frames, truth):
    """(seconds per tracked frame, phases per frame, mean Dice) of one ``deform_pfmt`` run (compiled already)."""
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        result = run_schedule(tracker, frames, {0: truth[0]})
        per_frame = float(np.mean([f.seconds for f in result.frames if f.source is not None]))
    finally:
        tracker.close()
    phases = {k: v / (len(frames) - 1) for k, v in tracker.timer.seconds.items()}
    mean_dice = np.mean([dice(m, t) for m, t in zip(result.masks[1:], truth[1:])])
    return per_frame, phases, float(mean_dice)


def paired_rounds(frames, truth, others: dict, rounds=ROUNDS):
    """Medians over ``rounds`` rounds, each timing pfseg (both schemes) and every other tool once, back to back.

    This machine's speed swings by 30 % over minutes (the same sequence took 139 and 190 ms per frame in one
    run of this benchmark), so a ratio is taken within each round, where both sides saw the same machine, and
    its median reported.  ``others`` maps a tool's name to a callable running it once on one frame.  Returns
    (pfseg's median seconds per frame, its phases in its median round, its Dice, the sparse field's median
    seconds and Dice, {tool: median seconds}, {tool: median ratio pfseg / tool}, {tool: median ratio sparse /
    tool}).
    """
    narrow_config, sparse_config = load_config(), load_config(overrides=list(SPARSE))
    warm_up(TRACKERS["deform_pfmt"], narrow_config)
    warm_up(TRACKERS["deform_pfmt"], sparse_config)
    narrow, sparse, tools = [], [], {name: [] for name in others}
    for _ in range(rounds):
        narrow.append(tracked_once(narrow_config, frames, truth))
        sparse.append(tracked_once(sparse_config, frames, truth))
        for name, run in others.items():
            tools[name].append(seconds(run, repeat=1))
    pf = np.array([r[0] for r in narrow])
    sp = np.array([r[0] for r in sparse])
    median_round = int(np.argsort(pf)[len(pf) // 2])
    times = {name: float(np.median(t)) for name, t in tools.items()}
    ratios = {name: float(np.median(pf / np.array(t))) for name, t in tools.items()}
    sparse_ratios = {name: float(np.median(sp / np.array(t))) for name, t in tools.items()}
    return (float(np.median(pf)), narrow[median_round][1], narrow[0][2], float(np.median(sp)), sparse[0][2], times,
            ratios, sparse_ratios)  # fmt: skip


def time_smoothing(n_frames=100, size=256, radius=40, trajectories=100):
    """Seconds to track an n_frames sequence with 64 particles, and to smooth that track with R trajectories."""
    from pfseg.smoothing import smooth_history

    frames, truth = blob_sequence(size, radius, n_frames + 1)
    config = load_config()
    warm_up(TRACKERS["deform_pfmt"], config)
    tracker = TRACKERS["deform_pfmt"](config, np.random.default_rng(0))
    try:
        t0 = time.perf_counter()
        run_schedule(tracker, frames, {0: truth[0]})
        track_s = time.perf_counter() - t0
    finally:
        tracker.close()
    smooth_history(tracker.history, frames.shape[1:], {0: truth[0]}, 2, rng=np.random.default_rng(0))  # compile
    t0 = time.perf_counter()
    smooth_history(tracker.history, frames.shape[1:], {0: truth[0]}, trajectories, rng=np.random.default_rng(0))
    return track_s, time.perf_counter() - t0


def time_io(frames, masks):
    """Seconds per frame to read a PNG folder of the frames and write the masks as pfseg does."""
    from skimage import io as skio

    from pfseg.io.readers import read_sequence
    from pfseg.io.writers import write_masks

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "frames"
        folder.mkdir()
        for t, f in enumerate(frames):
            skio.imsave(folder / f"{t}.png", (f * 255).astype(np.uint8), check_contrast=False)
        read = seconds(lambda: read_sequence(folder))
        outs = iter(Path(tmp) / f"out{k}" for k in range(REPEAT))

        def write():
            out = next(outs)  # write_masks wants a fresh folder each time
            out.mkdir()
            write_masks(out, masks)

        write = seconds(write)
    return (read + write) / len(frames)


def skimage_tools(frame, init_mask) -> dict:
    """scikit-image's two Chan-Vese fits of ``frame`` from ``init_mask``, as callables by name."""
    from skimage.segmentation import chan_vese, morphological_chan_vese

    init_ls = np.where(init_mask, 1.0, -1.0)
    return {
        "skimage chan_vese": lambda: chan_vese(frame, mu=0.2, max_num_iter=ITERATIONS, tol=0.0, init_level_set=init_ls),
        "skimage morphological_chan_vese": lambda: morphological_chan_vese(
            frame, ITERATIONS, init_level_set=init_mask.astype(np.int8)
        ),
    }


def simpleitk_tools(frame, init_mask) -> dict:
    """SimpleITK's dense Chan-Vese and sparse-field geodesic active contour on ``frame``, as callables by name."""
    import SimpleITK as sitk

    from pfseg.levelset import sdf_from_mask

    image = sitk.GetImageFromArray(frame.astype(np.float32))
    phi = sitk.GetImageFromArray(sdf_from_mask(init_mask).astype(np.float32))

    def dense_cv():
        f = sitk.ScalarChanAndVeseDenseLevelSetImageFilter()
        f.SetNumberOfIterations(ITERATIONS)
        f.SetMaximumRMSError(0.0)
        f.SetCurvatureWeight(0.2)
        f.Execute(phi, image)

    speed = sitk.Cast(sitk.BoundedReciprocal(sitk.GradientMagnitudeRecursiveGaussian(image, 1.5)), sitk.sitkFloat32)

    def sparse_gac():
        f = sitk.GeodesicActiveContourLevelSetImageFilter()
        f.SetNumberOfIterations(ITERATIONS)
        f.SetMaximumRMSError(0.0)
        f.SetPropagationScaling(1.0)
        f.SetCurvatureScaling(0.5)
        f.SetAdvectionScaling(1.0)
        f.Execute(phi, speed)

    return {"SimpleITK dense Chan-Vese": dense_cv, "SimpleITK sparse-field GAC": sparse_gac}


def peak_memory_mb(n_frames=200, size=512, radius=80):
    """Peak resident memory of ``pfseg track`` (a separate process) on an n_frames x size^2 int16 volume.

    Frames over ``input.stream_above_mb`` as float32 (200 x 512 x 512 is 210 MB) are read from the file a
    slab at a time, so the peak is what the track holds (particles, masks, history), not the frames.
    """
    import SimpleITK as sitk

    frames, truth = blob_sequence(size, radius, n_frames)
    with tempfile.TemporaryDirectory() as tmp:
        vol = Path(tmp) / "seq.nii.gz"
        sitk.WriteImage(sitk.GetImageFromArray((frames * 1000).astype(np.int16)), str(vol))
        init = Path(tmp) / "init.png"
        from skimage import io as skio

        skio.imsave(init, (truth[0] * 255).astype(np.uint8), check_contrast=False)
        # VmHWM, the high-water mark of this process image: ru_maxrss keeps the forking parent's resident size
        # across exec, so a big benchmark parent would inflate it (measured: 1635 MB against 1191 MB)
        code = (
            "import sys\nfrom pfseg.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]\n"
            "print('PEAK_KB', hwm)"
        )
        t0 = time.perf_counter()
        run = subprocess.run(
            [sys.executable, "-c", code, "track", str(vol), "--init", str(init), "-o", str(Path(tmp) / "out"), "-q"],
            capture_output=True,
            text=True,
        )
        elapsed = time.perf_counter() - t0
    peak = [line for line in run.stdout.splitlines() if line.startswith("PEAK_KB")]
    if run.returncode != 0 or not peak:
        raise RuntimeError(f"pfseg track failed: {run.stderr.strip()}")
    return int(peak[0].split()[1]) / 1024, elapsed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=6, help="frames per sequence (the first is the outline)")
    parser.add_argument("--memory", action="store_true", help="also measure peak memory on 200 frames of 512x512")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the tables to this file")
    args = parser.parse_args(argv)
    print(f"{os.cpu_count()} cores; times are per frame, medians of {ROUNDS} rounds (the particle counts': the best "
          "of 2 runs)", flush=True)  # fmt: skip

    lines = [
        "| frame | object radius | deform_pfmt (64 particles) | Dice | skimage chan_vese | ratio | "
        "skimage morph. CV | ratio | SimpleITK dense CV | ratio | SimpleITK sparse GAC | ratio | "
        "ms per particle-step | band pixel updates per s | sparse scheme | Dice | ratio to chan_vese |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    phase_lines = [
        "| frame | object radius | "
        + " | ".join(["propose", "mode_track", "weight", "estimate", "history", "resample", "I/O"])
        + " |",
        "|---|---|" + "---|" * 7,
    ]
    per = {}
    cases = [("blob", 256, 40), ("blob", 512, 40), ("blob", 512, 80), ("hard", 256, HARD_RADIUS),
             ("hard", 512, HARD_RADIUS), ("wiggly", 256, WIGGLY_RADIUS)]  # fmt: skip
    for kind, size, radius in cases:
        frames, truth = SEQUENCES[kind](size, radius, args.frames)
        tools = {**skimage_tools(frames[1], truth[0]), **simpleitk_tools(frames[1], truth[0])}
        pf, phases, mean_dice, sp, sparse_dice, others, ratios, sparse_ratios = paired_rounds(frames, truth, tools)
        io_s = time_io(frames, truth)
        per[(kind, size, radius)] = pf
        if kind == "wiggly":
            per["wiggly_length"] = outline_length(truth) / outline_length(blob_sequence(size, 40, args.frames)[1])
        cells = [f"{1000 * pf:.0f} ms", f"{mean_dice:.3f}"]
        for name, t in others.items():
            cells += [f"{1000 * t:.0f} ms", f"{ratios[name]:.2f}"]
        step_ms, updates = band_updates_per_second(pf, truth[1:])
        cells += [f"{step_ms:.3f}", f"{updates / 1e6:.1f} M"]
        cells += [f"{1000 * sp:.0f} ms", f"{sparse_dice:.3f}", f"{sparse_ratios['skimage chan_vese']:.2f}"]
        lines.append(f"| {kind} {size}x{size} | {radius:g} | " + " | ".join(cells) + " |")
        phase_lines.append(
            f"| {kind} {size}x{size} | {radius:g} | "
            + " | ".join(
                f"{1000 * phases.get(k, 0.0):.1f}"
                for k in ("propose", "mode_track", "weight", "estimate", "history", "resample")
            )
            + f" | {1000 * io_s:.1f} |"
        )
        print(lines[-1], flush=True)

    thread_lines = thread_table(cases, args.frames)
    radius_lines, linearity = radius_table(args.frames)
    frames, truth = blob_sequence(256, 40, args.frames)
    count_lines = ["| particles | ms per frame (256x256) | per particle |", "|---|---|---|"]
    for n in (16, 32, 64, 128):
        pf, _, _ = time_pfseg(frames, truth, n, repeat=2)
        count_lines.append(f"| {n} | {1000 * pf:.0f} | {1000 * pf / n:.2f} |")
        print(count_lines[-1], flush=True)

    scaling = [
        f"512x512 / 256x256, same object (radius 40): {per[('blob', 512, 40)] / per[('blob', 256, 40)]:.2f}x (a dense-grid method: 4x)",
        f"512x512 with the object scaled to radius 80 / 256x256 radius 40: {per[('blob', 512, 80)] / per[('blob', 256, 40)]:.2f}x "
        f"(contour twice as long; a dense-grid method: 4x)",
        f"ms per 100 px of contour at radius {RADII[-1]} / at radius 40, {RADIUS_FRAME}x{RADIUS_FRAME}, the median "
        f"of the rounds' ratios: {linearity['narrow']:.2f}, sparse field {linearity['sparse']:.2f} (a cost linear in "
        "the contour's length: 1.00)",
        f"wiggly outline (perimeter {per['wiggly_length']:.1f}x the blob's, the same area) / blob, 256x256: "
        f"{per[('wiggly', 256, WIGGLY_RADIUS)] / per[('blob', 256, 40)]:.2f}x",
    ]
    track_s, smooth_s = time_smoothing()
    smoothing = [
        f"smoothing a 100-frame 256x256 track of 64 particles with 100 trajectories: {smooth_s:.1f} s, "
        f"tracking it took {track_s:.1f} s ({smooth_s / track_s:.2f}x)"
    ]
    print(smoothing[0], flush=True)
    memory = []
    if args.memory:
        peak, elapsed = peak_memory_mb()
        long_peak, long_elapsed = peak_memory_mb(LONG_FRAMES, 512, 40)
        memory = [
            f"peak resident memory, `pfseg track` on 200 frames of 512x512 with 64 particles: {peak:.0f} MB "
            f"({elapsed:.0f} s in all)",
            f"the same on {LONG_FRAMES} frames of 512x512 (object radius 40; the frames are "
            f"{4 * LONG_FRAMES * 512 * 512 / 2**20:.0f} MB as float32, read a slab at a time): {long_peak:.0f} MB "
            f"({long_elapsed:.0f} s in all)",
        ]
    text = "\n".join(
        [
            f"Time per frame, the median of {ROUNDS} rounds that each time every tool once (ratio = the median "
            "over the rounds of deform_pfmt's time / the other tool's on one frame, both timed in the round):",
            "",
            *lines,
            "",
            "deform_pfmt phases, ms per frame (I/O: reading the PNG frame and writing its mask):",
            "",
            *phase_lines,
            "",
            f"Cost against the object's size on a {RADIUS_FRAME}x{RADIUS_FRAME} frame, the medians of {ROUNDS} rounds "
            "that each track every radius once (a cost linear in the contour's length keeps the ms per 100 px "
            "columns constant):",
            "",
            *radius_lines,
            "",
            f"Two threads against one (`tracker.workers` 2 and 1, alternated {ROUNDS} times; medians):",
            "",
            *thread_lines,
            "",
            "Cost against the number of particles:",
            "",
            *count_lines,
            "",
            *[f"- {s}" for s in scaling + smoothing + memory],
        ]
    )
    print()
    emit(text, args.markdown)


if __name__ == "__main__":
    main()
