"""pfseg's stages in memory: track -> smooth -> sysid, each a function of the one before's result.

Files are outputs, not the way stages talk: :mod:`pfseg.pipeline` reads the
input once, calls these and writes what each returns.  ``pfseg smooth`` and
``pfseg sysid`` on an output folder go through the same functions, with a
loader in front that rebuilds their inputs from the files.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from .config import Config, SmootherConfig, config_from_dict, updated
from .errors import PfsegError
from .init import initial_objects
from .io.common import Sequence
from .io.readers import SLICED_KINDS
from .levelset import SCHEMES
from .memory import release_freed, use_one_arena
from .metrics import dice
from .smc import ParticleHistory
from .tracking import TRACKERS, FrameResult, assess, planned_steps, track_frames, warm_up
from .tracking.base import warm_frames, warm_run

# a smoothed frame whose Dice with the tracked one is below this counts as changed by the smoother
CHANGED_DICE = 0.95


@dataclass
class Tracked:
    """What the track stage made of a sequence.

    ``keys`` maps each key frame to its given outline; ``frames`` holds the
    per-frame results (masks, probabilities, report numbers); ``history``
    the particles for the smoother (None for the single tracker).
    """

    sequence: Sequence
    config: Config
    seed: int
    init: dict  # the --init spec, the point and the key frames, as the report shows them
    keys: dict
    frames: list[FrameResult]
    history: ParticleHistory | None
    method: str
    timings: dict = field(default_factory=dict)

    @cached_property
    def masks(self) -> np.ndarray:
        """(T, M, N) bool: stacked once (the writers, the report, smooth and sysid all read it)."""
        return np.stack([f.mask for f in self.frames])

    @property
    def bridged(self) -> list[int]:
        """The frames filled between two key frames, and those beyond the outlines where the object ended.

        The smoother keeps their masks (its one-way runs would undo a bridge, and have no particles beyond).
        """
        return [f.index for f in self.frames if "bridge" in f.extra or "ended" in f.extra]

    @property
    def ended(self) -> list[int]:
        """The frames beyond the outlines where the object has ended (empty on purpose, not lost)."""
        return [f.index for f in self.frames if "ended" in f.extra]

    @property
    def probability(self):
        """Each frame's probability map, made when read (a list of them all would be a frame-sized array each)."""
        return (f.probability for f in self.frames) if self.config.output.probability else None


@dataclass
class Smoothed:
    """What the smooth stage made of a track: masks (T, M, N), probabilities and per-frame numbers."""

    masks: np.ndarray
    probability: np.ndarray
    frames: list[dict]
    smoother: SmootherConfig
    timings: dict = field(default_factory=dict)
    moves: dict | None = None  # sweeps, proposals and acceptance of the moves; None when there were none
    kept: list = field(default_factory=list)  # frames whose tracked masks were kept (bridges, ended frames)

    @property
    def mean_dice(self) -> float:
        """Mean Dice between the tracked and the smoothed masks."""
        return float(np.mean([f["dice_tracked_vs_smoothed"] for f in self.frames]))

    @property
    def changed(self) -> list[int]:
        """Frames the smoother changed: Dice with the tracked mask below ``CHANGED_DICE``."""
        return [f["index"] for f in self.frames if f["dice_tracked_vs_smoothed"] < CHANGED_DICE]


def _no_progress(total):
    return contextlib.nullcontext(None)


def track_sequence(
    sequence: Sequence,
    init: str,
    config: Config,
    seed: int = 0,
    point: str | None = None,
    progress_factory=None,
    notice=None,
    names: dict | None = None,
):
    """Track the region from the outline(s) ``init`` gives through every frame of ``sequence``.

    Parameters
    ----------
    sequence : Sequence
    init : str
        ``--init`` spec (mask image, label volume, circle:X,Y,R, box:X0,Y0,X1,Y1, auto).
    config : Config
        With a number for ``tracker.K`` (``auto`` is resolved by :func:`pfseg.pipeline.run`).
    seed : int
        Seed of the one ``numpy.random.Generator`` every random draw comes from.
    point : str, optional
        ``X,Y`` pixel whose region ``init: auto`` keeps.
    progress_factory : callable(total) -> context manager with ``update(n)``, optional
    notice : callable(str), optional
        Told, once, when the kernels are being compiled (a first run).
    names : dict, optional
        ``{label value: (name, colour or None)}`` of the objects of a labelled ``init`` (``--labels``).

    Returns
    -------
    Tracked, or LabelledTrack
        A :class:`~pfseg.objects.LabelledTrack` when ``init`` holds several
        objects (label values), a Tracked of each inside it.
    """
    if config.tracker.K == "auto":
        raise PfsegError(
            "tracker.K: auto is for pfseg run (a first pass, sysid, then a second pass); give a number for pfseg track"
        )
    timings: dict[str, float | dict] = {}
    t0 = time.perf_counter()
    ic = config.init
    objects = initial_objects(init, sequence, point, ic.auto_iterations, ic.min_area, labels=ic.labels)
    timings["init"] = time.perf_counter() - t0

    use_one_arena()  # before the tracker's worker threads start (pfseg.memory)
    tracker_cls = TRACKERS[config.tracker.method]
    # numba compiles on a first run (later runs load its cache): timed apart from tracking
    timings["compile"] = warm_up(tracker_cls, config, notice)
    described = {"spec": init, "point": point}
    if len(objects) > 1:
        from .objects import track_objects

        return track_objects(sequence, objects, config, seed, described, timings, progress_factory, names)
    (keys,) = objects.values()
    tracker = tracker_cls(config, np.random.default_rng(seed))
    t1 = time.perf_counter()
    try:
        bridged = config.tracker.bridging == "both_ends"
        with (progress_factory or _no_progress)(planned_steps(len(sequence), keys, bridged)) as bar:
            result = track_frames(tracker, sequence.frames, keys, frame_progress(bar), bridged)
    finally:
        tracker.close()
    timings["track"] = time.perf_counter() - t1
    if tracker.timer.seconds:
        timings["track_phases"] = {k: round(v, 4) for k, v in tracker.timer.seconds.items()}
    assess(result.frames, tracker.n)
    return Tracked(
        sequence=sequence,
        config=config,
        seed=seed,
        init={**described, "key_frames": sorted(int(k) for k in keys)},
        keys=keys,
        frames=result.frames,
        history=tracker.history,
        method=tracker.name,
        timings=timings,
    )


def frame_progress(bar):
    """The callback a schedule calls after every step: memory given back, the progress bar moved."""

    def each_frame(n):
        release_freed()  # a long run's resident memory stays near its live data
        if bar is not None:
            bar.update(n)

    return each_frame


def smooth_tracked(
    history: ParticleHistory, tracked_masks, key_frames, smoother: SmootherConfig, frames=None, config=None, kept=()
) -> Smoothed:
    """Smooth a track: ``smoother.trajectories`` backward trajectories per run, drawn with ``smoother.method``.

    Parameters
    ----------
    history : ParticleHistory
        The track's particles and the dynamics that moved them.
    tracked_masks : (T, M, N) bool ndarray
        The track's masks (the key frames' outlines are kept; the rest is
        compared with the smoothed masks).
    key_frames : iterable of int
    smoother : SmootherConfig
    frames : (T, M, N) ndarray, optional
        The frames the track was made from, with ``config`` its config:
        needed for ``smoother.moves`` > 0, which re-evaluate the image.
        Without them the trajectories are not moved.
    config : Config, optional
    kept : iterable of int
        Frames whose tracked masks stay as they are: the bridges between key
        frames, which the smoother's one-way runs would undo.

    Returns
    -------
    Smoothed
    """
    from .smoothing import smooth_history

    tracked_masks = np.asarray(tracked_masks, dtype=bool)
    t0 = time.perf_counter()
    key_masks = {int(k): tracked_masks[int(k)] for k in key_frames}
    moves = None
    if smoother.moves > 0 and frames is not None and config is not None:
        moves = smoothing_moves(
            config, smoother.moves, frames, key_masks, tracked_masks, history, smoother.halfway_pull
        )
    try:
        result = smooth_history(
            history,
            tracked_masks.shape[1:],
            key_masks,
            trajectories=smoother.trajectories,
            method=smoother.method,
            rng=np.random.default_rng(smoother.seed),
            moves=moves,
            n_frames=len(tracked_masks),
        )
    except ValueError as exc:  # a history without a transition model, or one this pfseg cannot read
        raise PfsegError(f"cannot smooth this track: {exc}") from None
    for t in kept:
        result.masks[t] = tracked_masks[t]
        result.probability[t] = (tracked_masks[t] * 255).astype(result.probability.dtype)
    frames = []
    for t, info in enumerate(result.frames):
        a, b = tracked_masks[t], result.masks[t]
        frames.append(
            {
                "index": t,
                "key": bool(info["key"]) if info else False,
                "area_px": int(b.sum()),
                "tracked_area_px": int(a.sum()),
                "dice_tracked_vs_smoothed": round(float(dice(a, b)), 6),
                "distinct_particles": info["distinct"] if info else 0,
                "moved_trajectories": info.get("moved", 0) if info else 0,
            }
        )
    summary = None
    if result.moves is not None and moves is not None:
        m = result.moves
        summary = {"sweeps": moves.sweeps, "proposals": m.proposals, "acceptance": round(m.acceptance, 4)}
    timings = {"smooth": time.perf_counter() - t0}
    return Smoothed(result.masks, result.probability, frames, smoother, timings, summary, sorted(int(t) for t in kept))


def smoothing_moves(
    config: Config, sweeps: int, frames, key_masks: dict, tracked_masks, history: ParticleHistory, halfway_pull=None
):
    """What the smoother's moves need (:class:`pfseg.smoothing.Moves`), or a PfsegError naming what to change.

    ``sweeps`` and ``halfway_pull`` (default ``config.smoother``'s) are the smoothing's own.
    """
    from .smoothing import Moves
    from .tracking.frame_terms import ImageTerms, mode_tracking, rebuildable, speck_area

    reason = rebuildable(config)
    if reason is not None:
        raise PfsegError(
            f"smoother.moves re-evaluates the image, which it cannot under {reason}; set smoother.moves: 0"
        )
    mt = mode_tracking(config, bool((history.model or {}).get("mode_tracking", True)))
    terms = ImageTerms(config, frames, key_masks, tracked_masks)
    pull = config.smoother.halfway_pull if halfway_pull is None else halfway_pull
    return Moves(sweeps, terms, mt, {k: speck_area(m) for k, m in key_masks.items()}, pull)


# the warm-up track is smoothed with this many trajectories: enough to run every kernel of the smoother
_WARM_TRAJECTORIES = 4


def compile_kernels(config: Config) -> dict:
    """Compile (or load from numba's cache) every method's kernels and the smoother's; seconds of each.

    What ``pfseg compile`` runs once after installing, so that a first real
    run (or every worker of a first batch) does not wait for numba.
    """
    seconds = {}
    for name, cls in TRACKERS.items():
        seconds[name] = warm_up(cls, replace(config, tracker=replace(config.tracker, method=name)))
    for scheme in SCHEMES:  # the other level-set scheme's kernels too, so switching it does not compile
        if scheme != config.levelset.scheme:
            levelset = replace(config.levelset, scheme=scheme)
            seconds[f"levelset {scheme}"] = warm_up(TRACKERS["deform_pfmt"], replace(config, levelset=levelset))
    t0 = time.perf_counter()
    result, history = warm_run(TRACKERS["deform_pfmt"], config)
    assert history is not None  # a particle tracker keeps its particles
    smoother = replace(config.smoother, trajectories=_WARM_TRAJECTORIES, moves=1)  # the moves' kernels too
    smooth_tracked(history, result.masks, {0}, smoother, warm_frames()[0], config)
    seconds["smoother"] = time.perf_counter() - t0  # with the tiny track it smooths
    return seconds


@dataclass
class TrackOutput:
    """What ``pfseg smooth`` needs of a track output folder, read back from its files."""

    report: dict
    history: ParticleHistory
    config: Config
    sequence: Sequence
    masks: np.ndarray
    key_frames: list

    @property
    def bridged(self) -> list[int]:
        """The frames the track filled between two key frames or ended beyond them (:attr:`Tracked.bridged`)."""
        return [int(f["index"]) for f in self.report.get("frames", []) if f.get("bridge") or f.get("ended")]


def load_track_output(track_out: Path) -> TrackOutput:
    """The report, particles, config, input frames and masks of a ``pfseg track`` output, or a PfsegError."""
    from .io.outputs import read_track_report, tracked_masks
    from .pipeline import read_input

    report, history = read_track_report(track_out)
    config = config_from_dict(report.get("config"))
    recorded = report.get("input") or {}
    source = recorded.get("absolute_path") or recorded.get("path")
    if not source or not Path(source).exists():
        raise PfsegError(
            f"the input frames of {str(track_out)!r} are gone: {source!r} does not exist; "
            "put them back where they were tracked from"
        )
    if recorded.get("kind") not in SLICED_KINDS:  # a track of 2-D frames from before --axis was refused for them
        config = updated(config, "input", axis="z")
    sequence = read_input(source, config)
    shape = list(sequence.frames.shape[1:])
    if shape != list(recorded.get("frame_shape", shape)) or len(sequence) != recorded.get("n_frames", len(sequence)):
        raise PfsegError(
            f"the input {source!r} changed since it was tracked ({len(sequence)} frames of {shape}, "
            f"tracked {recorded.get('n_frames')} of {recorded.get('frame_shape')}); track it again"
        )
    masks = tracked_masks(track_out, len(sequence), sequence.frames.shape[1:])
    keys = [int(k) for k in (report.get("init") or {}).get("key_frames", [])]
    return TrackOutput(report, history, config, sequence, masks, keys)
