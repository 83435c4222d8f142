"""The robust benchmark's generators: each seed a different, reproducible sequence within the stated ranges."""

import json

import numpy as np
import pytest

from benchmarks.generators import COMMON, KINDS
from benchmarks.kinds import GENERATORS, make_sequence
from benchmarks.robust import case_row, parse_seeds, suspect_quality
from benchmarks.smoothing import summary


@pytest.mark.parametrize("kind", list(GENERATORS))
def test_each_kind_is_reproducible_and_within_its_ranges(kind):
    a, b, other = make_sequence(kind, 3), make_sequence(kind, 3), make_sequence(kind, 4)
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.truth, b.truth)
    assert a.frames.shape != other.frames.shape or not np.array_equal(a.frames, other.frames)
    T, h, w = a.frames.shape
    lo, hi = KINDS[kind].get("n_frames", COMMON["n_frames"])
    assert lo <= T <= hi and COMMON["height"][0] <= h <= COMMON["height"][1]
    assert COMMON["width"][0] <= w <= COMMON["width"][1]
    assert np.isfinite(a.frames).all() and a.truth.shape == a.frames.shape
    r_lo, r_hi = KINDS[kind].get("radius", COMMON["radius"])
    radius = np.sqrt(a.truth[0].sum() / np.pi)
    # the sliver of kind h starts thin; every other kind starts at its drawn size (the shape's ripple aside)
    assert radius > 0 and (kind == "h" or 0.75 * r_lo <= radius <= 1.25 * r_hi)


def test_scores_and_suspect_quality():
    truth = np.zeros((4, 10, 10), bool)
    truth[:, 2:8, 2:8] = True
    d = np.array([1.0, 0.9, 0.4, 0.7])
    row = case_row("x", "a", "m", d, truth, {0: truth[0]}, 0.1, suspect=[False, False, True, False])
    assert row["frames"] == 3 and row["counted"] == 0 and abs(row["mean"] - 2.0 / 3) < 1e-9
    q = suspect_quality([row])
    assert q["poor_frames"] == 2 and q["flagged"] == 1 and q["recall"] == 0.5 and q["precision"] == 1.0
    assert parse_seeds("0-2,7") == [0, 1, 2, 7]


def test_lost_frames_are_also_counted_over_the_frames_that_show_the_object_and_empty_truths_apart():
    truth = np.zeros((5, 20, 20), bool)
    truth[:4, 4:14, 4:14] = True  # the last frame has no object
    d = np.array([1.0, 0.3, 0.2, 0.9, 1.0])
    cnr = np.array([5.0, 0.4, 3.0, 2.0, np.nan])  # frame 1 does not show the object
    row = case_row("x", "j", "m", d, truth, {0: truth[0]}, 0.1, cnr=cnr)
    assert (row["lost"], row["counted"]) == (2, 3) and (row["lost_visible"], row["counted_visible"]) == (1, 2)
    assert (row["empty"], row["empty_hit"]) == (1, 1)
    assert case_row("x", "j", "m", d, truth, {0: truth[0]}, 0.1)["counted_visible"] == 3  # no cnr: all seen
    from benchmarks.robust import markdown

    row["suspect"] = [False] * 5
    row["s_per_frame"] = 0.1
    assert "| j | 3 / 1 / 1 | 50.0 % lost where seen; 1 / 1 empty |" in markdown([row], ["m"])


def test_visibility_is_contrast_over_the_pixel_noise():
    from benchmarks.visibility import frame_cnr, pixel_noise, sequence_cnr

    rng = np.random.default_rng(0)
    truth = np.zeros((2, 96, 96), bool)
    truth[:, 30:60, 30:60] = True
    # a smooth illumination ramp does not count as noise; the contrast is measured against the ring around
    ramp = np.linspace(0.0, 1.0, 96)[None, :]
    frames = np.stack([ramp + 0.5 * truth[0], ramp + 0.05 * truth[1]]) + rng.normal(0, 0.1, (2, 96, 96))
    assert pixel_noise(frames[0]) == pytest.approx(0.1, rel=0.1)
    cnr = sequence_cnr(frames, truth)
    assert cnr[0] == pytest.approx(5.0, rel=0.15) and cnr[1] < 1.0
    assert np.isnan(frame_cnr(frames[0], np.zeros((96, 96), bool)))
    with pytest.raises(ValueError, match="differ in shape"):
        sequence_cnr(frames, truth[:1])


def test_compare_flags_only_a_kind_moved_beyond_the_tolerance_and_the_seed_noise(tmp_path):
    import json

    from benchmarks.compare import per_kind, table

    def run(path, means):
        rows = [
            {"case": f"{k}{i}", "kind": k, "method": "deform_pfmt", "mean": m, "dice": [m, m]}
            for k, ms in means.items()
            for i, m in enumerate(ms)
        ]
        path.write_text(json.dumps({"rows": rows}), encoding="utf-8")
        return {r["case"]: r for r in rows}

    before = run(tmp_path / "a.json", {"a": [0.9, 0.8], "b": [0.9, 0.9], "c": [0.5, 0.7]})
    after = run(tmp_path / "b.json", {"a": [0.9, 0.8], "b": [0.9, 0.91], "c": [0.5, 0.8]})
    noise = run(tmp_path / "n.json", {"a": [0.9, 0.8], "b": [0.9, 0.95], "c": [0.5, 0.71]})
    rows = {r["kind"]: r for r in per_kind(before, after, noise)}
    assert rows["a"]["identical"] == 2 and not rows["a"]["flag"]  # bit for bit the same
    assert rows["b"]["change"] == pytest.approx(0.005) and not rows["b"]["flag"]  # within the seed noise (0.025)
    assert rows["c"]["change"] == pytest.approx(0.05) and rows["c"]["flag"] and rows["c"]["identical"] == 1
    assert "| c | 2 |" in table(list(rows.values()))
    assert not per_kind(before, after)[0]["flag"]  # without noise only the tolerance counts: a unchanged


def test_labelled_cases_hold_every_object_with_its_own_key_slice():
    from benchmarks.anatomy import MIN_TRUTH_PX
    from benchmarks.objects import CASES, labelled_case, overlap_px, table

    bg = labelled_case("basal_ganglia_l_axial")
    assert sorted(bg.names) == [1, 2, 3] and len(bg.frames) == len(bg.truth)
    keys = {v: next(iter(k)) for v, k in bg.keys.items()}
    assert len(set(keys.values())) == 3  # three different key slices
    for v, k in keys.items():
        assert np.array_equal(bg.keys[v][k], bg.truth[k] == v)
    present = np.stack([(bg.truth == v).sum(axis=(1, 2)) >= MIN_TRUTH_PX for v in bg.names]).any(axis=0)
    assert present[0] and present[-1]  # the slices where some object is, no more
    lr = labelled_case("ventricles_lr_axial")
    assert list(lr.names.values()) == ["lateral_ventricle_left", "lateral_ventricle_right"]
    assert all(list(k) == [0] for k in lr.keys.values())
    a = np.zeros((2, 4, 4), bool)
    a[:, :2] = True
    assert overlap_px({1: a, 2: a.copy()}) == 16 and overlap_px({1: a, 2: ~a}) == 0
    rows = {("ventricles_lr_axial", "names"): lr.names}
    for run in ("single", "outside", "settle"):
        rows[("ventricles_lr_axial", run)] = {
            "dice": {1: [0.9, 0.8], 2: [0.7, 0.7]},
            "overlap": [3, 0],
            "seconds": [1.0, 1.0],
        }
    text = table(rows, ["ventricles_lr_axial"], [0, 1])
    assert "| ventricles_lr_axial | lateral_ventricle_left | 0.8500 (0.8000) |" in text and "| 1.00x |" in text
    assert set(CASES) >= {"ventricles_lr_axial", "basal_ganglia_l_axial"}


def test_smoothing_summary_counts_outlier_frames_apart_and_leaves_key_frames_out():
    """Kind c's outlier frames (and each kind of them) are summarised apart; key frames never count."""
    row = {
        "case": "c1000",
        "keys": [0],
        "track_s": 2.0,
        "smooth_s_0": 0.5,
        "smooth_s_2": 3.0,
        "outliers": [None, "blob", None, "hole"],
        "dice": {"track": [1.0, 0.8, 0.9, 0.7], "moves_0": [1.0, 0.8, 0.9, 0.72], "moves_2": [1.0, 0.9, 0.88, 0.8]},
    }
    s = summary([row], [0, 2])
    assert s["c"]["track"] == pytest.approx(0.8) and s["c"]["moves_2"] == pytest.approx((0.9 + 0.88 + 0.8) / 3)
    assert s["c: outlier frames"]["moves_2"] == pytest.approx(0.85)
    assert s["c: outlier frames"]["worst_moves_2"] == pytest.approx(0.85 - 0.75)
    assert s["c: blob frames"]["track"] == pytest.approx(0.8) and "c: noise frames" not in s
    assert s["c"]["ratio_2"] == pytest.approx(1.5)


def test_css_tracking_summary_pairs_the_proposals_per_kind_and_over_all():
    from benchmarks.css_tracking import summary as css_summary

    def row(case, method, mean, seconds):
        return {"case": case, "kind": case[0], "method": method, "mean": mean, "seconds": seconds}

    rows = [
        row("d1", "stp", 0.9, 2.0),
        row("d1", "css", 0.8, 6.0),
        row("e1", "stp", 0.7, 1.0),
        row("e1", "css", 0.9, 2.0),
    ]
    s = css_summary(rows)
    assert s["d"]["diff"] == pytest.approx(-0.1) and s["d"]["time_ratio"] == pytest.approx(3.0)
    assert s["all"]["n"] == 2 and s["all"]["css"] == pytest.approx(0.85) and s["all"]["stp_worst"] == 0.7
    assert s["all"]["time_ratio"] == pytest.approx(8.0 / 3.0)


def test_css_minima_counts_distinct_and_low_minima_per_frame():
    from benchmarks.css_minima import distinct, summarise

    a = np.zeros((10, 10), bool)
    a[2:6, 2:6] = True
    b = np.zeros((10, 10), bool)
    b[5:9, 5:9] = True
    # the same mask twice is one minimum, represented by its lower cost
    assert distinct([a, b, a.copy()], np.array([3.0, 1.0, 2.0])) == [1, 2]
    frame = {
        (1, "css"): (np.array([1.0, 9.0]), np.array([5.0]), 0),
        (1, "spherical"): (np.array([2.0]), np.array([7.0]), 1),
    }
    rows = {(r["scale"], r["sampling"]): r for r in summarise([frame], n_samples=2)}
    assert rows[(1, "css")]["minima"] == 2 and rows[(1, "css")]["low"] == 1  # 9 is more than 5 nats above 1
    assert rows[(1, "spherical")]["low"] == 1 and rows[(1, "spherical")]["unsettled"] == 0.5


def test_sensor_field_simulates_the_stated_model_and_every_filter_runs():
    from benchmarks import sensor_field as sf

    np.testing.assert_allclose(sf.U.T @ sf.U, np.eye(sf.NODES), atol=1e-12)  # an orthonormal basis
    seqs = [sf.simulate(s) for s in range(40)]
    steps = np.concatenate([np.diff(s.coefficients, axis=0) for s in seqs])
    assert abs(steps[:, 0].var() / sf.DELTA_S - 1) < 0.15 and abs(steps[:, 1:].var() / sf.DELTA_R - 1) < 0.1
    assert abs(np.mean([s.failed.mean() for s in seqs]) - sf.FAIL) < 0.02
    np.testing.assert_array_equal(sf.simulate(3).readings, seqs[3].readings)
    results = sf.run("dev", 2, 20)
    rows = sf.summary(results)
    assert set(rows) == set(sf.FILTERS) and rows["pfmt"]["time"] == 1.0
    assert all(len(v["rmse_steps"]) == sf.STEPS and np.isfinite(v["rmse"]).all() for v in results.values())
    # the floor is a floor: told which sensors failed, the Kalman filter beats a PF on the same data
    assert rows["oracle"]["mean"] < rows["bootstrap"]["mean"]
    assert "| pfmt |" in sf.markdown(results, "dev", 2, 20)


def test_sensor_field_particle_sweep_tabulates_and_plots_every_count(tmp_path):
    from benchmarks import sensor_field as sf

    table = sf.sweep("dev", 2, [10, 20])
    assert sorted(table) == [10, 20] and set(table[10]) == set(sf.FILTERS)
    # the same draws at N = 20 as the main run at N = 20: the sweep reruns, it does not resample differently
    assert table[20]["pfmt"]["mean"] == sf.summary(sf.run("dev", 2, 20))["pfmt"]["mean"]
    text = sf.sweep_markdown(table, 20)
    assert "| N = 10 | N = 20 |" in text and "[1.00x]" in text.splitlines()[4]
    sf.plot_sweep(table, 20, tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").stat().st_size > 0


def test_evidence_benchmark_measures_the_key_frame_as_the_tracker_does():
    from benchmarks import evidence as ev
    from benchmarks.cases import load_case
    from pfseg.config import load_config
    from pfseg.levelset.energy import evidence

    band = load_config().energy.stats_band
    frames, truth, _ = load_case("a0")
    assert ev.key_cnrs("a0", band) == [evidence(np.asarray(frames[0], np.float64), truth[0], band)]
    text = ev.markdown({"a": [5.0, 7.0], "real": [0.3, 1.5]}, "dev")
    assert "| a | 2 | 5.00 | 6.00 | 7.00 | 1.000 | 0 |" in text and "| real | 2 | 0.30 | 0.90 | 1.50 |" in text


def test_interpolation_anchors_keep_the_keys_and_fill_between():
    from benchmarks.anchors import ANCHORS, available_anchors, bracket, keys_every
    from benchmarks.interp import markdown, shape_alone

    from .helpers import dice, disk

    assert keys_every(12, 5) == [0, 5, 10, 11] and bracket(7, [0, 5, 10]) == (5, 10, 0.4)
    shape = (30, 50)
    keys = {0: disk(shape, 15, 10, 6), 6: disk(shape, 15, 40, 6)}
    truth = {t: disk(shape, 15, 10 + 5 * t, 6) for t in range(7)}
    filled = {name: ANCHORS[name](keys, 7) for name in available_anchors()}
    filled["pfseg_shape"] = shape_alone(keys, 7)
    for name, masks in filled.items():
        assert np.array_equal(masks[0], keys[0]) and np.array_equal(masks[6], keys[6]), name
    assert np.array_equal(filled["copy_nearest"][2], keys[0]) and np.array_equal(filled["copy_nearest"][4], keys[6])
    assert filled["sdf_linear"][3].sum() < 0.5 * truth[3].sum()  # the two disks do not overlap: a blend thins out
    for name in ("sdf_centroid", "pfseg_shape"):  # aligned first, the disk keeps its size on its way
        assert min(dice(filled[name][t], truth[t]) for t in range(7)) > 0.9, name
    rows = [
        {"case": "c", "k": 6, "method": m, "mean": float(np.mean([dice(f[t], truth[t]) for t in range(1, 6)])),
         "s_per_slice": 0.0}
        for m, f in filled.items()
    ]  # fmt: skip
    table = markdown(rows, list(filled))
    assert "| 6 | 1 |" in table and "pfseg_shape" in table


def test_same_outputs_sees_a_changed_number_or_pixel_and_nothing_else(tmp_path):
    from skimage import io as skio

    from benchmarks.same_outputs import compare

    for name, area, timing in (("a", 10, 1.5), ("b", 10, 2.5)):
        (tmp_path / name / "masks").mkdir(parents=True)
        report = {"schema_version": 2, "timings": {"total": timing}, "frames": [{"area_px": area}]}
        (tmp_path / name / "report.json").write_text(json.dumps(report))
        skio.imsave(tmp_path / name / "masks" / "0000.png", np.zeros((4, 4), np.uint8), check_contrast=False)
    assert compare(tmp_path / "a", tmp_path / "b") == []  # timings differ between any two runs
    (tmp_path / "b" / "report.json").write_text(json.dumps({"frames": [{"area_px": 11}]}))
    skio.imsave(tmp_path / "b" / "masks" / "0000.png", np.full((4, 4), 255, np.uint8), check_contrast=False)
    assert compare(tmp_path / "a", tmp_path / "b") == [
        "masks/0000.png: differs",
        "report.json.frames[0].area_px: 10 -> 11",
    ]


def test_seed_noise_resumes_where_it_stopped_and_reports_the_largest_difference(tmp_path, monkeypatch):
    from benchmarks import seed_noise

    calls = []

    def fake_evaluate(cases, methods, seed=0):
        (case,) = cases
        calls.append((case, seed))
        mean = {"a1000": 0.9, "a1001": 0.8}[case] + 0.01 * seed
        return [{"case": case, "kind": "a", "method": "deform_pfmt", "mean": mean, "lost": 0, "counted": 10,
                 "s_per_frame": 0.1, "features": [{}]}]  # fmt: skip

    monkeypatch.setattr(seed_noise, "evaluate", fake_evaluate)
    seed_noise.measured(["a1000"], [0, 1, 2], tmp_path)  # interrupted after the first case
    rows = seed_noise.measured(["a1000", "a1001"], [0, 1, 2], tmp_path)
    assert calls.count(("a1000", 0)) == 1 and len(calls) == 6 and len(rows) == 6
    assert "features" not in rows[0]
    table = seed_noise.markdown(rows, [0, 1, 2], "header")
    assert "| a | 2 | 0.8500 | 0.8600 | 0.8700 | 0.0200 | 0.0 % / 0.0 % / 0.0 % | 0.800 / 0.810 / 0.820 |" in table


def test_the_ends_cases_run_past_the_structure_and_score_its_empty_slices():
    from benchmarks.anatomy import MIN_TRUTH_PX
    from benchmarks.ends import EndsCase, ends_case, scored

    case = ends_case("putamen_l", "z", margin=3)
    areas = case.truth.sum(axis=(1, 2))
    assert areas[:3].max() < MIN_TRUTH_PX and areas[-3:].max() < MIN_TRUTH_PX and areas[case.key] == areas.max()
    truth = np.zeros((4, 6, 6), bool)
    truth[1:3, 0:5, 0:5] = True  # slices 1, 2 covered (25 px); 0 and 3 empty
    masks = truth.copy()
    masks[3, 5, 5] = True  # one pixel put on an empty slice
    row = scored(EndsCase("toy", np.zeros(truth.shape), truth, key=1), masks)
    assert row["dice"] == 1.0 and row["empty"] == 2 and row["left_empty"] == 1 and row["area_on_empty"] == 0.5


def test_the_speed_benchmarks_wiggly_outline_is_three_blob_perimeters_at_the_blobs_area():
    from benchmarks.speed import blob_sequence, outline_length, wiggly_sequence

    _, wiggly = wiggly_sequence(256, 3)
    _, blob = blob_sequence(256, 40, 3)
    assert 2.9 < outline_length(wiggly) / outline_length(blob) < 3.2
    assert abs(wiggly.sum() / blob.sum() - 1.0) < 0.02
