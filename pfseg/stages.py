"""pfseg's stages in memory: track -> smooth -> sysid, each a function of the one before's result.

A run tracks a list of objects (one for a single region): every stage takes
and returns all of them, and one object is the case of one label.  Files are
outputs, not the way stages talk: :mod:`pfseg.pipeline` reads the input once,
calls these and writes what each returns.  ``pfseg smooth`` and ``pfseg
sysid`` on an output folder go through the same functions, with a reader in
front that rebuilds their inputs from the files (:mod:`pfseg.inputs`).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import replace

import numpy as np

from .config import Config, SmootherConfig, check
from .errors import PfsegError
from .init import initial_objects
from .io.common import Sequence
from .labels import ONE_OBJECT, label_set
from .levelset import SCHEMES
from .memory import release_freed, use_one_arena
from .metrics import dice
from .objects import PaintedFrames, disjoint, probability_of, saw_others, stepped_jointly
from .parallel_compile import SMOOTHER, mark_warm, precompile, warm_up_key
from .results import Smoothed, Track, Tracked
from .smc import ParticleHistory
from .tracking import TRACKERS, assess, planned_steps, track_frames, warm_up
from .tracking.joint import run_joint
from .tracking.warm import warm_frames, warm_run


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
    k_of: dict | None = None,
    compile_also: tuple = (),
) -> Track:
    """Track every object the outline(s) ``init`` gives through every frame of ``sequence``.

    Parameters
    ----------
    sequence : Sequence
    init : str
        ``--init`` spec (mask image, label volume, circle:X,Y,R, box:X0,Y0,X1,Y1, auto).
    config : Config
        With a number for ``tracker.K`` (``auto`` is resolved by :func:`pfseg.pipeline.run`).
    seed : int
        Seed of the one ``numpy.random.Generator`` every random draw comes from (one per object,
        each seeded with it).
    point : str, optional
        ``X,Y`` pixel whose region ``init: auto`` keeps.
    progress_factory : callable(total) -> context manager with ``update(n)``, optional
    notice : callable(str), optional
        Told, once, when the kernels are being compiled (a first run).
    names : dict, optional
        ``{label value: (name, colour or None)}`` of the objects of a labelled ``init`` (``--labels``).
    k_of : dict, optional
        ``{label value: K}``: an object's own ``tracker.K`` (``tracker.K: auto`` measures one per object).
    compile_also : tuple of str
        Warm-ups of the stages after this one (:data:`pfseg.parallel_compile.SMOOTHER` for ``pfseg run``
        that smooths): on a first run their kernels compile beside the tracker's, on the other cores.

    Returns
    -------
    Track
        A :class:`~pfseg.results.Tracked` per object (label value), masks disjoint.
    """
    check(config, "track")
    timings: dict[str, float | dict] = {}
    t0 = time.perf_counter()
    ic = config.init
    objects = initial_objects(init, sequence, point, ic.auto_iterations, ic.min_area, labels=ic.labels)
    timings["init"] = time.perf_counter() - t0
    labels = [ONE_OBJECT] if len(objects) == 1 else label_set(objects, names)
    keys = list(objects.values()) if len(objects) == 1 else [objects[lab.value] for lab in labels]
    configs = [_own_k(config, (k_of or {}).get(lab.value)) for lab in labels]

    use_one_arena()  # before the tracker's worker threads start (pfseg.memory)
    tracker_cls = TRACKERS[config.tracker.method]
    # numba compiles on a first run (later runs load its cache): timed apart from tracking
    timings["compile"] = warm_up(tracker_cls, config, notice, also=compile_also)
    trackers = [tracker_cls(c, np.random.default_rng(seed)) for c in configs]
    t1 = time.perf_counter()
    try:
        results = _track_objects(trackers, sequence.frames, keys, config, progress_factory or _no_progress)
    finally:
        for tr in trackers:
            tr.close()
    timings["track"] = time.perf_counter() - t1
    tracks = []
    described = {"spec": init, "point": point}
    for lab, tr, res, k, c in zip(labels, trackers, results, keys, configs):
        assess(res.frames, tr.n)
        phases = {"track_phases": {p: round(v, 4) for p, v in tr.timer.seconds.items()}} if tr.timer.seconds else {}
        value = {"label": lab.value} if len(labels) > 1 else {}  # which object of a labelled --init
        own: dict = {**described, **value, "key_frames": sorted(int(t) for t in k)}
        tracks.append(Tracked(sequence, c, seed, own, k, res.frames, tr.history, tr.name, phases, lab))
    return Track(tracks, timings)


def _own_k(config: Config, k) -> Config:
    return config if k is None else replace(config, tracker=replace(config.tracker, K=int(k)))


def _track_objects(trackers, frames, keys: list, config: Config, factory) -> list:
    """Every object's TrackResult: stepped side by side (:func:`stepped_jointly`), or each alone, then disjoint.

    An object bridged between outlines is held to the shape its keys imply, so
    objects are then tracked one by one: a pixel two of them claim goes to the
    more probable (:func:`~pfseg.objects.disjoint`), a key frame's outline first.
    """
    if stepped_jointly(config, keys):
        with factory(len(frames) * len(trackers)) as bar:
            return run_joint(
                trackers, frames, keys, config.init.coupling, config.energy.stats_band, frame_progress(bar)
            )
    bridged = config.tracker.bridging == "both_ends"
    with factory(sum(planned_steps(len(frames), k, bridged) for k in keys)) as bar:
        results = [track_frames(tr, frames, k, frame_progress(bar), bridged) for tr, k in zip(trackers, keys)]
    if len(results) > 1:
        probabilities = [np.stack([probability_of(f) for f in r.frames]) for r in results]
        masks = disjoint([r.masks for r in results], probabilities, keys)
        for r, m in zip(results, masks):
            for f in r.frames:
                f.mask = m[f.index]
    return results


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


def smooth_objects(objects, smoother: SmootherConfig, frames=None, config: Config | None = None) -> list[Smoothed]:
    """Smooth each object's track (:func:`smooth_tracked`), then keep the smoothed masks disjoint.

    Parameters
    ----------
    objects : list
        One per object, each with ``history``, ``masks`` (T, M, N), ``key_frames`` and ``bridged``
        (the frames whose tracked masks stay): a :class:`~pfseg.results.Tracked` or a
        :class:`~pfseg.inputs.TrackOutput`.
    smoother : SmootherConfig
    frames, config : optional
        The frames the track was made from and its config: ``smoother.moves`` > 0 re-evaluate the
        image on them (each object on the frames as its tracker saw them: the others painted in
        under ``coupling: outside``, :class:`~pfseg.objects.PaintedFrames`).

    A pixel two smoothed objects claim goes to the one whose smoothed probability
    is higher (a tie to the object listed first); each object's per-frame
    numbers are then measured again.
    """
    masks = [np.asarray(x.masks, bool) for x in objects]
    keys = [x.key_frames for x in objects]
    seen = [frames] * len(objects)
    if frames is not None and config is not None and saw_others(config, keys):
        union = np.zeros(masks[0].shape, bool)
        for m in masks:
            union |= m
        seen = [PaintedFrames(frames, m, union, config.energy.stats_band) for m in masks]
    smoothed = [
        smooth_tracked(x.history, m, k, smoother, f, config, kept=x.bridged)
        for x, m, k, f in zip(objects, masks, keys, seen)
    ]
    if len(smoothed) == 1:
        return smoothed
    apart = disjoint([s.masks for s in smoothed], [s.probability for s in smoothed], keys)
    for s, m, tracked in zip(smoothed, apart, masks):
        s.masks = m
        for f in s.frames:
            t = f["index"]
            f["area_px"] = int(m[t].sum())
            f["dice_tracked_vs_smoothed"] = round(float(dice(tracked[t], m[t])), 6)
    return smoothed


def smoothing_moves(
    config: Config, sweeps: int, frames, key_masks: dict, tracked_masks, history: ParticleHistory, halfway_pull=None
):
    """What the smoother's moves need (:class:`pfseg.smoothing.Moves`), or a PfsegError naming what to change.

    ``sweeps`` and ``halfway_pull`` (default ``config.smoother``'s) are the smoothing's own.
    """
    from .smoothing import Moves
    from .smoothing.frame_terms import ImageTerms, speck_area
    from .tracking.particle_work import mode_tracking_settings

    check(replace(config, smoother=replace(config.smoother, moves=sweeps)), "smooth")
    mt = mode_tracking_settings(config, bool((history.model or {}).get("mode_tracking", True)))
    terms = ImageTerms(config, frames, key_masks, tracked_masks)
    pull = config.smoother.halfway_pull if halfway_pull is None else halfway_pull
    return Moves(sweeps, terms, mt, {k: speck_area(m) for k, m in key_masks.items()}, pull)


# the warm-up track is smoothed with this many trajectories: enough to run every kernel of the smoother
_WARM_TRAJECTORIES = 4


def warm_ups(config: Config) -> list[str]:
    """The warm-ups ``pfseg compile`` runs for ``config`` (:mod:`pfseg.parallel_compile`'s names), in order.

    Every method at the configured level-set scheme, the default method at
    the other schemes (so switching it does not compile), then the smoother.
    """
    keys = [warm_up_key(name, config.levelset.scheme) for name in TRACKERS]
    keys += [warm_up_key("deform_pfmt", s) for s in SCHEMES if s != config.levelset.scheme]
    return keys + [SMOOTHER]


def run_warm_up(key: str, config: Config) -> float:
    """Run warm-up ``key`` of :func:`warm_ups` for ``config``, each kernel compiled here; its seconds."""
    if key == SMOOTHER:
        return warm_smoother(config)
    method, scheme = key.split("/")
    config = replace(config, tracker=replace(config.tracker, method=method))
    return warm_up(TRACKERS[method], replace(config, levelset=replace(config.levelset, scheme=scheme)), parallel=False)


def warm_smoother(config: Config) -> float:
    """Smooth a tiny warm-up track with every kernel of the smoother (its moves too); seconds, the track's included."""
    t0 = time.perf_counter()
    result, history = warm_run(TRACKERS["deform_pfmt"], config)
    assert history is not None  # a particle tracker keeps its particles
    smoother = replace(config.smoother, trajectories=_WARM_TRAJECTORIES, moves=1)  # the moves' kernels too
    smooth_tracked(history, result.masks, {0}, smoother, warm_frames()[0], config)
    return time.perf_counter() - t0


def compile_kernels(config: Config) -> dict:
    """Compile (or load from numba's cache) every method's kernels and the smoother's; seconds of each.

    What ``pfseg compile`` runs once after installing, so that a first real
    run (or every worker of a first batch) does not wait for numba.  On an
    empty cache the kernels of every warm-up are first compiled in several
    processes at once (``in parallel``, absent when that did not run), then
    each warm-up loads them.
    """
    keys = warm_ups(config)
    t0 = time.perf_counter()
    ran = precompile(keys, processes=config.tracker.workers or None)
    seconds = {"in parallel": time.perf_counter() - t0} if ran else {}
    for key in keys:
        seconds[key] = run_warm_up(key, config)
    mark_warm(keys)
    return seconds
