import dataclasses
from pathlib import Path

import pytest
import yaml

from pfseg.config import Config, config_from_dict, config_to_dict, load_config, parse_override
from pfseg.errors import PfsegError
from pfseg.tracking import TRACKERS

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_defaults_file_matches_schema_defaults():
    assert load_config(CONFIGS / "default.yaml") == Config()


@pytest.mark.parametrize("name", ["default.yaml", "mri.yaml", "video.yaml"])
def test_presets_load(name):
    assert isinstance(load_config(CONFIGS / name), Config)


def test_round_trip_through_dict():
    cfg = load_config(overrides=["levelset.iterations=7", "input.window=[-100, 200]"])
    assert config_from_dict(config_to_dict(cfg)) == cfg
    assert cfg.input.window == (-100.0, 200.0)


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Config().levelset.iterations = 3


def test_choices_are_the_registries_names():
    """Every key whose names a registry owns takes them from it, in its order: one list, not two copies."""
    import importlib

    from pfseg.config import SECTIONS, choices_of

    registries = 0
    for cls in SECTIONS.values():
        for f in dataclasses.fields(cls):
            if "registry" in f.metadata:
                module, name = f.metadata["registry"].split(":")
                assert choices_of(f.metadata) == tuple(getattr(importlib.import_module(module), name))
                assert f.default in choices_of(f.metadata)
                registries += 1
    assert registries >= 10
    method = next(f for f in dataclasses.fields(type(Config().tracker)) if f.name == "method")
    assert set(choices_of(method.metadata)) == set(TRACKERS)
    with pytest.raises(PfsegError, match=r"tracker\.resampling: 'sorted' is not allowed; choose one of systematic, "):
        load_config(overrides=["tracker.resampling=sorted"])


@pytest.mark.parametrize(
    "data, message",
    [
        ({"levelset": {"iteratons": 3}}, r"levelset\.iteratons: unknown key; allowed keys are iterations"),
        ({"levelsets": {}}, r"levelsets: unknown config section"),
        ({"levelset": {"iterations": "many"}}, r"levelset\.iterations: expected an integer, got 'many'"),
        ({"levelset": {"iterations": 2.5}}, r"levelset\.iterations: expected an integer"),
        ({"levelset": {"iterations": 0}}, r"levelset\.iterations: must be >= 1, got 0"),
        ({"levelset": {"dt": 0}}, r"levelset\.dt: must be > 0"),
        ({"levelset": {"dt": 3}}, r"levelset\.dt: must be <= 1.0, got 3"),
        ({"energy": {"potential": "cauchy"}}, r"energy\.potential: 'cauchy' is not allowed; choose one of squared"),
        ({"energy": {"mu": True}}, r"energy\.mu: expected a number"),
        ({"energy": {"mu": None}}, r"energy\.mu: must not be null"),
        ({"input": {"window": [5]}}, r"input\.window: expected a pair of numbers"),
        ({"input": {"window": [5, 1]}}, r"input\.window: expected lo < hi"),
        ({"input": {"window": [0, float("inf")]}}, r"input\.window: expected finite numbers"),
        ({"energy": {"mu": float("nan")}}, r"energy\.mu: expected a finite number"),
        ({"input": {"percentiles": [-1, 99]}}, r"input\.percentiles: percentiles must lie in \[0, 100\]"),
        ({"tracker": {"method": "kalman"}}, r"tracker\.method: 'kalman' is not allowed"),
        ({"tracker": 3}, r"tracker: expected a mapping"),
        (["a"], r"config: expected a mapping"),
    ],
)
def test_bad_values_name_the_dotted_path(data, message):
    with pytest.raises(PfsegError, match=message):
        config_from_dict(data)


@pytest.mark.parametrize(
    "text, message",
    [
        ("levelset.iterations", r"expected section\.key=value"),
        ("iterations=3", r"expected section\.key=value"),
        ("a.b.c=3", r"expected section\.key=value"),
        ("levelset.iterations=[1,", r"not valid YAML"),
    ],
)
def test_bad_override(text, message):
    with pytest.raises(PfsegError, match=message):
        parse_override(text)


def test_override_wins_over_file(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump({"levelset": {"iterations": 11, "dt": 0.3}}))
    cfg = load_config(p, ["levelset.iterations=12"])
    assert cfg.levelset.iterations == 12 and cfg.levelset.dt == 0.3


def test_override_of_unknown_section():
    with pytest.raises(PfsegError, match=r"unknown section 'levelsett'"):
        load_config(overrides=["levelsett.iterations=3"])


@pytest.mark.parametrize(
    "text, message",
    [
        ("levelset: [1, 2\n", r"is not valid YAML at line"),
        ("- 1\n- 2\n", r"expected a mapping of sections"),
    ],
)
def test_broken_yaml_files(tmp_path, text, message):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(PfsegError, match=message):
        load_config(p)


def test_missing_config_file(tmp_path):
    with pytest.raises(PfsegError, match="does not exist"):
        load_config(tmp_path / "nope.yaml")


def test_empty_yaml_is_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("# nothing\n")
    assert load_config(p) == Config()


def test_smoother_choices_are_the_backward_registry_and_k_takes_auto():
    from pfseg.config import choices_of
    from pfseg.smc import BACKWARD

    fld = {f.name: f for f in dataclasses.fields(Config().smoother)}["method"]
    assert list(choices_of(fld.metadata)) == list(BACKWARD)
    assert load_config(overrides=["tracker.K=auto"]).tracker.K == "auto"
    assert load_config(overrides=["tracker.K=12"]).tracker.K == 12
    for bad, message in (
        ("tracker.K=often", "give a number or one of auto"),
        ("tracker.K=2", "must be >= 3"),
        ("tracker.K=3.5", "expected an integer"),
    ):
        with pytest.raises(PfsegError, match=message):
            load_config(overrides=[bad])


def test_a_pair_is_given_to_set_as_window_is_given_to_the_cli():
    """``--set input.percentiles=2,98`` reads as ``=[2,98]`` (as ``--window 5,5`` is written); one bad item is named."""
    from pfseg.config import load_config

    assert list(load_config(None, ["input.percentiles=2,98"]).input.percentiles) == [2, 98]
    assert list(load_config(None, ["input.percentiles=[2, 98]"]).input.percentiles) == [2, 98]
    assert list(load_config(None, ["input.window=1e3,5e3"]).input.window) == [1000.0, 5000.0]
    with pytest.raises(PfsegError, match=r"expected a pair of numbers \[lo, hi\], got \[2, 'x'\]"):
        load_config(None, ["input.percentiles=2,x"])


@pytest.mark.parametrize(
    "overrides, command, message",
    [
        (["tracker.K=auto"], "track", "tracker.K: auto is for pfseg run"),
        (["tracker.K=auto", "tracker.method=affine_pfmt"], "run", "tracker.K: auto needs tracker.method: deform_pfmt"),
        (["tracker.method=single"], "run", "pipeline.smooth: true needs a particle method"),
        (["pipeline.smooth=false"], "run", "pipeline.sysid_source: smooth needs pipeline.smooth: true"),
        (["smoother.moves=2", "energy.illumination=field"], "smooth", "set smoother.moves: 0$"),
        (["smoother.moves=2", "energy.illumination=field"], "run", r"set smoother.moves: 0 \(or pipeline.smooth"),
    ],
)
def test_the_rules_between_keys_are_checked_in_one_place(overrides, command, message):
    from pfseg.config import check

    with pytest.raises(PfsegError, match=message):
        check(load_config(overrides=overrides), command)


def test_a_config_each_command_accepts():
    from pfseg.config import check

    for command in ("track", "smooth", "run"):
        check(Config(), command)
    check(load_config(overrides=["tracker.K=auto"]), "run")
    check(load_config(overrides=["smoother.moves=2", "energy.illumination=field", "pipeline.smooth=false",
                                 "pipeline.sysid_source=track"]), "run")  # fmt: skip  # no smoothing, no moves
