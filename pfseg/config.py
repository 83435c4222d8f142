"""The configuration schema: frozen dataclasses, strict validation, YAML in and out.

Every section is a frozen dataclass whose fields carry their allowed values
or range in ``metadata``.  :func:`load_config` merges, in order, the built-in
defaults, an optional YAML file and ``--set section.key=value`` overrides,
and rejects unknown keys, wrong types and out-of-range values with a
:class:`~pfseg.errors.PfsegError` that names the dotted path.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from .errors import PfsegError


def _choice(default, choices, doc):
    """A key that takes one of ``choices``: the config's own switches, which no registry holds."""
    return field(default=default, metadata={"choices": tuple(choices), "doc": doc})


def _registry(default, where: str, doc):
    """A key that takes a name of the registry ``where`` (``"module:NAME"``), read when a value is checked.

    The registry is the one owner of the names (a scheme added there is a choice here); it is imported
    only when a config is validated or documented, so a bare ``Config()`` and ``pfseg --help`` stay light.
    """
    return field(default=default, metadata={"registry": where, "doc": doc})


def choices_of(meta) -> tuple:
    """The names a key's metadata allows: its registry's (in the registry's order) or its own list."""
    if "registry" in meta:
        import importlib

        module, name = meta["registry"].split(":")
        return tuple(getattr(importlib.import_module(module), name))
    return tuple(meta.get("choices", ()))


def _num(default, lo=None, hi=None, doc="", lo_open=False):
    return field(default=default, metadata={"range": (lo, hi), "lo_open": lo_open, "doc": doc})


@dataclass(frozen=True)
class InputConfig:
    axis: str = _registry(
        "z",
        "pfseg.io.axes:AXES",
        "volume axis to slice along (image axes; z is the first axis of SimpleITK's (z, y, x) array)",
    )
    window: tuple | None = field(
        default=None, metadata={"doc": "fixed intensity window [lo, hi] (CT); null = robust percentiles"}
    )
    percentiles: tuple = field(
        default=(1.0, 99.0), metadata={"doc": "robust normalisation percentiles [lo, hi] over the whole sequence"}
    )
    series: str | None = field(
        default=None, metadata={"doc": "DICOM SeriesInstanceUID to read when a folder holds several"}
    )
    nan: str = _registry(
        "refuse",
        "pfseg.io.readers:NAN_POLICIES",
        "NaN/Inf voxels: an error naming the frames, or filled with their frame's median",
    )
    stream_above_mb: float = _num(
        128.0, 0.0, None, "frames over this many MB as float32 are read from the file a slab at a time "
        "(volumes sliced along z, image folders) instead of held in memory; the result is the same"
    )  # fmt: skip


@dataclass(frozen=True)
class EnergyConfig:
    kind: str = _choice(
        "region",
        ("region", "edge", "mixed"),
        "observation energy: Chan-Vese region, geodesic edge, or their weighted sum",
    )
    potential: str = _registry("truncated", "pfseg.levelset:POTENTIALS", "error potential rho of the region term")
    potential_scale: float = _num(
        0.35, 0.0, 10.0, "sigma/tau of the robust potential as a fraction of the contrast |c_in - c_out|", lo_open=True
    )
    region_stats: str = _registry(
        "fixed",
        "pfseg.levelset.energy:STATS_MODES",
        "where c_in/c_out come from: a band around the contour, a window around it, fixed from the key frame, or the whole frame",
    )
    stats_band: float = _num(
        6.0, 1.0, 100.0, "width in pixels of the band (or window margin) used for region statistics"
    )
    mu: float = _num(0.2, 0.0, 5.0, "weight of the length (curvature) term")
    edge_weight: float = _num(
        0.5, 0.0, 1.0, "weight of the edge energy when kind is mixed (region gets 1 - edge_weight)"
    )
    edge_sigma: float = _num(
        1.5, 0.0, 20.0, "Gaussian smoothing (pixels) before the gradient of the edge energy", lo_open=True
    )
    edge_lambda: float = _num(
        0.05,
        0.0,
        10.0,
        "gradient scale lambda of g(s) = 1 / (1 + (s/lambda)^2), image normalised to [0, 1]",
        lo_open=True,
    )
    balloon: float = _num(
        0.0, -1.0, 1.0, "constant inflation (+) or deflation (-) speed of the edge flow, pixels per step"
    )
    presmooth: float = _num(
        1.0,
        0.0,
        10.0,
        "particle trackers: Gaussian std (pixels) of the frames the particles see, at most a third of the key region's inscribed radius; 0 = off",
    )
    occlusion: str = _choice(
        "neutral",
        ("neutral", "none"),
        "particle trackers: pixels that, smoothed, lie beyond every intensity the key frame showed in and around the region (an occluder) count as neither inside nor outside and leave the contour to its prior (neutral), or count as they are (none)",
    )
    evidence: str = _choice(
        "measured",
        ("measured", "full"),
        "particle trackers: weight of the image energy against the shape prior, from the key frame's smoothed contrast-to-noise ratio (measured), or always 1 (full)",
    )
    illumination: str = _choice(
        "none",
        ("none", "field"),
        "particle trackers: region intensities as they were at the key frame (none), or a smooth field per region (inside, outside) fitted each frame given the last estimate, the particles seeing the frame through it (field: shade, gain changes, bias fields, a contrast that reverses)",
    )
    illumination_fit: str = _choice(
        "frame",
        ("frame", "particle", "sampled"),
        "illumination: field: how the fields are estimated: once per frame for the whole cloud given the last estimate (frame); per particle, refitted given each particle's contour and its weight gaining the random walk's density (particle: PF-MT); or drawn from the random walk with the rest of each particle's state and only weighted (sampled: the full-dimension particle filter, for comparison)",
    )
    illumination_degree: int = _num(
        2,
        0,
        2,
        "illumination: field: degree of the 2-D Legendre polynomials of each region's field (0: a gain and offset per frame)",
    )
    illumination_prior: float = _num(
        200.0,
        0.0,
        1e9,
        "illumination: field: how strongly a frame's fields are pulled to the last frame's, in pixels per coefficient (the random walk's ridge weight; 0 = refit freely)",
    )


@dataclass(frozen=True)
class LevelSetConfig:
    iterations: int = _num(40, 1, 10000, "level-set steps per frame")
    band_width: float = _num(4.0, 2.0, 50.0, "half width in pixels of the narrow band that is evolved")
    dt: float = _num(0.4, 0.0, 1.0, "time step (pixels per step at unit speed)", lo_open=True)
    reinit_every: int = _num(5, 1, 1000, "steps between reinitialisations of the signed distance")
    scheme: str = _registry(
        "narrow", "pfseg.levelset.evolve:SCHEMES", "narrow: the whole band moves; sparse: the zero layer only"
    )


@dataclass(frozen=True)
class TrackerConfig:
    method: str = _registry(
        "deform_pfmt",
        "pfseg.tracking:TRACKERS",
        "tracking method: particle filter with mode tracking on a deformation or affine basis, "
        "Condensation (affine, no mode tracking) or a single per-frame level set",
    )
    n_particles: int = _num(64, 1, 4096, "number of particles")
    K: int | str = field(
        default=8,
        metadata={
            "range": (3, 256),
            "keywords": ("auto",),
            "doc": "deform_pfmt: number of normal-deformation basis points on "
            "the contour; auto (pfseg run only): a first pass, sysid, "
            "and a second pass with the K it measured",
        },
    )
    interpolation: str = _registry(
        "spline", "pfseg.tracking.bases:INTERPOLATIONS", "deform_pfmt: periodic interpolation of the basis"
    )
    ar_coef: float = _num(0.7, -1.0, 1.0, "A of the Gauss-Markov velocity v_t = A v_(t-1) + n_t (A = ar_coef * I)")
    motion: str = _choice(
        "measured",
        ("measured", "fixed"),
        "particle trackers (stp proposal): the translation velocity's AR coefficient measured from the estimates' velocities, shrunk towards ar_coef (measured), or ar_coef (fixed)",
    )
    translation_noise: float = _num(1.0, 0.0, 100.0, "std of the translation velocity noise, pixels per frame")
    deform_noise: float = _num(
        0.03, 0.0, 1.0, "std of the normal-deformation noise, as a fraction of the object's equivalent radius"
    )
    affine_noise: float = _num(
        0.03, 0.0, 1.0, "affine_pfmt/condensation: std of the linear affine parameters per frame"
    )
    mt_iterations: int = _num(20, 0, 1000, "mode-tracking level-set steps per particle and frame")
    residual_var: float = _num(
        16.0,
        0.0,
        1000.0,
        "Delta_r of mode tracking: the pull (phi - phi_hat) / (Delta_r * band) towards the sampled contour; larger = freer",
        lo_open=True,
    )
    obs_scale: float = _num(
        0.5, 0.0, 1000.0, "sigma_obs^2 as a multiple of the key contour length (larger = flatter weights)", lo_open=True
    )
    shape_weight: float = _num(
        0.6, 0.0, 100.0, "weight of the shape memory: the key shape at the particle's affine pose (0 = off)"
    )
    ess_threshold: float = _num(0.5, 0.0, 1.0, "resample when ESS < ess_threshold * n_particles")
    resampling: str = _registry("systematic", "pfseg.smc.resampling:RESAMPLING", "resampling scheme")
    estimate: str = _choice(
        "mean", ("mean", "map"), "estimate: weighted-mean SDF thresholded at 0, or the MAP particle"
    )
    bridging: str = _choice(
        "both_ends",
        ("both_ends", "forward"),
        "frames between two key frames: tracked from both keys and held to the shape the keys imply, as far as "
        "the keys show the image can be trusted (both_ends), or tracked forwards from the lower key only (forward)",
    )
    workers: int = _num(0, 0, 256, "threads for mode tracking (0 = all cores)")
    frame_modes: str = _registry(
        "seen",
        "pfseg.tracking.jump:MODE_SETS",
        "which models a particle may explain its frame with, switched per particle as a Markov chain "
        "(docs/method.md, Frame modes): seen alone (seen); seen and absent, no object: an empty mask (absent); "
        "seen, absent and outlier, the frame not explained (outlier); seen, absent and lit, the light changed "
        "(lit); all four (jump). "
        "stp only: css weighs its minima as seen",
    )
    proposal: str = _registry(
        "stp",
        "pfseg.tracking.proposals:PROPOSALS",
        "importance sampling from the state-transition prior (stp) or "
        "covariance scaled sampling from the posterior's modes (css)",
    )
    css_scale: float = _num(
        8.0, 1.0, 16.0, "css: inflation s of the modes' covariances (samples from N(mode, s^2 H^-1))"
    )
    css_max_modes: int = _num(4, 1, 64, "css: distinct modes kept in the posterior mixture")
    css_iterations: int = _num(
        60, 1, 1000, "css: most level-set steps optimising a sample to its minimum (it stops once the region settles)"
    )
    css_max_spread: float = _num(
        5.0,
        0.1,
        100.0,
        "css: largest std of a proposal direction (after inflation), in units of the dynamics' noise std (the Hessian's eigenvalue floor)",
    )


@dataclass(frozen=True)
class InitConfig:
    auto_iterations: int = _num(200, 1, 10000, "level-set steps of the Chan-Vese segmentation behind --init auto")
    min_area: int = _num(4, 1, 10**9, "smallest initial region in pixels")
    labels: str = _choice(
        "each",
        ("each", "union"),
        "a mask or label volume with several non-zero values: each value is its own object (each), or every "
        "non-zero pixel is one object (union)",
    )
    coupling: str = _registry(
        "outside",
        "pfseg.tracking.joint:COUPLINGS",
        "several objects: each object's frames show what the others have held for 3 steps as its outside, and a "
        "pixel two claim is settled (outside), or only the settling (settle): to the longer holder (a key frame's "
        "outline for ever), then the more probable",
    )


@dataclass(frozen=True)
class OutputConfig:
    overview_frames: int = _num(12, 1, 64, "frames shown in overview.png")
    contour_points: int = _num(
        0, 0, 100000, "resample each contour to this many points (0 = one point per pixel of perimeter)"
    )
    probability: bool = field(default=False, metadata={"doc": "write probability/NNNN.png (0-255) per frame"})


@dataclass(frozen=True)
class SmootherConfig:
    method: str = _registry(
        "ffbsi",
        "pfseg.smc.backward:BACKWARD",
        "backward simulation: exact (ffbsi), by rejection with an exact fallback, or by a few "
        "Metropolis-Hastings moves from the filter's ancestor",
    )
    trajectories: int = _num(100, 1, 100000, "R, smoothed trajectories drawn per run")
    moves: int = _num(
        0,
        0,
        100,
        "sweeps of Metropolis-Hastings moves after backward simulation: each trajectory's contour may be replaced "
        "by one proposed from its smoothed neighbours (new support where the filter had none); 0 = backward "
        "simulation alone",
    )
    halfway_pull: float = _num(
        0.0,
        0.0,
        1e6,
        "the moves' halfway contours (between two smoothed neighbours) are mode-tracked with a pull towards them "
        "this many times the filter's (1 / (residual_var x reach)); 0 = not mode-tracked",
    )
    seed: int = _num(0, 0, 2**63 - 1, "seed of the smoother's random draws (pfseg smooth --seed overrides it)")


@dataclass(frozen=True)
class PipelineConfig:
    init: str | None = field(default=None, metadata={"doc": "--init spec of pfseg run (its --init overrides it)"})
    smooth: bool = field(default=True, metadata={"doc": "pfseg run: smooth the track"})
    sysid: bool = field(default=True, metadata={"doc": "pfseg run: identify the deformation's dimension and dynamics"})
    sysid_source: str = _choice(
        "smooth", ("smooth", "track"), "pfseg run: the masks sysid measures (smooth needs smooth: true)"
    )
    residual: float = _num(0.05, 0.0, 1.0, "pfseg run: sysid's share of power left above f_min", lo_open=True)
    first_pass_K: int = _num(8, 3, 256, "pfseg run with tracker.K: auto: K of the first tracking pass")


@dataclass(frozen=True)
class Config:
    input: InputConfig = field(default_factory=InputConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    levelset: LevelSetConfig = field(default_factory=LevelSetConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    init: InitConfig = field(default_factory=InitConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)


# section name -> its dataclass (each Config field is one, made by its default factory)
SECTIONS: dict[str, type] = {f.name: typing.get_type_hints(Config)[f.name] for f in dataclasses.fields(Config)}


def _type_name(tp) -> str:
    return {int: "an integer", float: "a number", str: "a string", bool: "true/false"}.get(tp, str(tp))


def coerce_field(section_cls, fld, value, path: str):
    """Check one value against its field's type, choices and range; return the stored value."""
    hints = get_type_hints(section_cls)
    tp = hints[fld.name]
    meta = fld.metadata
    optional = type(None) in getattr(tp, "__args__", ())
    if value is None:
        if optional:
            return None
        raise PfsegError(f"{path}: must not be null; default is {fld.default!r}")
    base = tp
    if optional:
        base = next(a for a in tp.__args__ if a is not type(None))
    keywords = meta.get("keywords", ())
    if keywords:  # a number, or one of a few words
        if isinstance(value, str):
            if value not in keywords:
                raise PfsegError(f"{path}: {value!r} is not allowed; give a number or one of {', '.join(keywords)}")
            return value
        base = int
    if base is tuple or getattr(base, "__origin__", None) is tuple:
        if isinstance(value, str) and "," in value:  # --set key=1,99, as --window 5,5 is written
            value = [_yaml_scalar(v) for v in value.split(",")]
        if (
            not isinstance(value, (list, tuple))
            or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        ):
            raise PfsegError(f"{path}: expected a pair of numbers [lo, hi], got {value!r}")
        lo, hi = float(value[0]), float(value[1])
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise PfsegError(f"{path}: expected finite numbers, got [{lo}, {hi}]")
        if not lo < hi:
            raise PfsegError(f"{path}: expected lo < hi, got [{lo}, {hi}]")
        if path.endswith("percentiles") and not (0.0 <= lo and hi <= 100.0):
            raise PfsegError(f"{path}: percentiles must lie in [0, 100], got [{lo}, {hi}]")
        return (lo, hi)
    if base is bool:
        if not isinstance(value, bool):
            raise PfsegError(f"{path}: expected true/false, got {value!r}")
        return value
    if base is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PfsegError(f"{path}: expected an integer, got {value!r}")
    elif base is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PfsegError(f"{path}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise PfsegError(f"{path}: expected a finite number, got {value}")
    elif base is str:
        if not isinstance(value, str):
            raise PfsegError(f"{path}: expected a string, got {value!r}")
    choices = choices_of(meta)
    if choices and value not in choices:
        raise PfsegError(f"{path}: {value!r} is not allowed; choose one of {', '.join(choices)}")
    lo, hi = meta.get("range", (None, None))
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        op = ">" if meta.get("lo_open") else ">="
        raise PfsegError(f"{path}: must be {op} {lo}, got {value}")
    if hi is not None and value > hi:
        raise PfsegError(f"{path}: must be <= {hi}, got {value}")
    return value


def _build_section(name: str, values: dict) -> Any:
    cls = SECTIONS[name]
    if not isinstance(values, dict):
        raise PfsegError(f"{name}: expected a mapping of keys, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        if key not in fields:
            raise PfsegError(f"{name}.{key}: unknown key; allowed keys are {', '.join(fields)}")
        kwargs[key] = coerce_field(cls, fields[key], value, f"{name}.{key}")
    return cls(**kwargs)


def updated(config: Config, section: str, **values) -> Config:
    """``config`` with keys of one section replaced, each checked as a config file's value would be.

    Values that are None are left as they are (an option the user did not give).
    """
    if section not in SECTIONS:
        raise PfsegError(f"{section}: unknown config section; allowed sections are {', '.join(SECTIONS)}")
    cls = SECTIONS[section]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    changes = {}
    for key, value in values.items():
        if value is None:
            continue
        if key not in fields:
            raise PfsegError(f"{section}.{key}: unknown key; allowed keys are {', '.join(fields)}")
        changes[key] = coerce_field(cls, fields[key], value, f"{section}.{key}")
    return dataclasses.replace(config, **{section: dataclasses.replace(getattr(config, section), **changes)})


def config_from_dict(data: dict | None) -> Config:
    """Validate a nested mapping (as read from YAML) into a :class:`Config`."""
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise PfsegError(f"config: expected a mapping of sections, got {type(data).__name__}")
    sections = {}
    for name, values in data.items():
        if name not in SECTIONS:
            raise PfsegError(f"{name}: unknown config section; allowed sections are {', '.join(SECTIONS)}")
        sections[name] = _build_section(name, values or {})
    return Config(**sections)


def config_to_dict(config: Config) -> dict:
    """Plain nested dict of a config (tuples as lists), for YAML/JSON output."""

    def plain(v):
        return list(v) if isinstance(v, tuple) else v

    return {
        f.name: {k: plain(v) for k, v in dataclasses.asdict(getattr(config, f.name)).items()}
        for f in dataclasses.fields(config)
    }


def _yaml_scalar(text: str):
    """One comma-separated item as a number where it is one (``5``, ``0.5``, ``1e3``: YAML 1.1 reads ``1e3`` as
    text), else as the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text.strip()


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``section.key=value`` into (section, key, YAML-parsed value)."""
    if "=" not in text:
        raise PfsegError(f"--set {text!r}: expected section.key=value, e.g. --set levelset.iterations=60")
    path, raw = text.split("=", 1)
    parts = path.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise PfsegError(f"--set {text!r}: expected section.key=value, e.g. --set levelset.iterations=60")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise PfsegError(f"--set {text!r}: value is not valid YAML ({exc.problem})") from None
    return parts[0], parts[1], value


def read_yaml(path: str | Path) -> dict:
    """Read a YAML config file into a dict, with clear errors."""
    path = Path(path)
    if not path.is_file():
        raise PfsegError(f"config file {str(path)!r} does not exist")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise PfsegError(f"config file {str(path)!r} is not valid YAML{where}: {problem}") from None
    except UnicodeDecodeError:
        raise PfsegError(f"config file {str(path)!r} is not a text file") from None
    if data is not None and not isinstance(data, dict):
        raise PfsegError(f"config file {str(path)!r}: expected a mapping of sections at the top level")
    return data or {}


def load_config(path: str | Path | None = None, overrides: tuple[str, ...] | list[str] = ()) -> Config:
    """Defaults, then the YAML file at ``path``, then ``section.key=value`` overrides."""
    data = read_yaml(path) if path is not None else {}
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for text in overrides:
        section, key, value = parse_override(text)
        if section not in SECTIONS:
            raise PfsegError(f"--set {text!r}: unknown section {section!r}; allowed sections are {', '.join(SECTIONS)}")
        current = data.setdefault(section, {})
        if not isinstance(current, dict):
            current = data[section] = {}
        current[key] = value
    return config_from_dict(data)


# the commands whose config check() knows
COMMANDS = ("track", "smooth", "run")


def rebuildable(config: Config) -> str | None:
    """None when the filter's image terms can be rebuilt offline (the smoother's moves), else why they cannot."""
    if config.energy.illumination != "none":
        return "energy.illumination: field (the filter's fitted fields are not stored)"
    return None


def check(config: Config, command: str) -> None:
    """Every rule between keys, for the command about to run; a PfsegError names what to change.

    Each key's own type, choices and range are checked when the config is
    read; these are the rules that join two keys, or a key and the command,
    in one place: ``tracker.K: auto`` (pfseg run only, with deform_pfmt and
    sysid), a run's smoothing (a particle method) and its sysid's masks, and
    the smoother's moves (they re-evaluate the image, which some energies
    cannot offline).
    """
    if command not in COMMANDS:
        raise ValueError(f"command must be one of {COMMANDS}, got {command!r}")
    tc, pc = config.tracker, config.pipeline
    if tc.K == "auto" and command != "run":
        raise PfsegError(
            "tracker.K: auto is for pfseg run (a first pass, sysid, then a second pass); give a number for pfseg track"
        )
    if command == "run":
        if pc.smooth and tc.method == "single":
            raise PfsegError(
                "pipeline.smooth: true needs a particle method, but tracker.method is single; "
                "set pipeline.smooth: false or pick deform_pfmt, affine_pfmt or condensation"
            )
        if pc.sysid and pc.sysid_source == "smooth" and not pc.smooth:
            raise PfsegError("pipeline.sysid_source: smooth needs pipeline.smooth: true (or set sysid_source: track)")
    smoothing = command == "smooth" or (command == "run" and pc.smooth)
    if smoothing and config.smoother.moves > 0 and rebuildable(config) is not None:
        way_out = " (or pipeline.smooth: false)" if command == "run" else ""
        raise PfsegError(
            f"smoother.moves re-evaluates the image, which it cannot under {rebuildable(config)}; "
            f"set smoother.moves: 0{way_out}"
        )
    if command == "run" and tc.K == "auto" and (tc.method != "deform_pfmt" or not pc.sysid):
        raise PfsegError("tracker.K: auto needs tracker.method: deform_pfmt and pipeline.sysid: true")
