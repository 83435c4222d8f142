"""NSSA against the Active Shape Model on landmark sequences with a known answer (`make bench-shapes`).

    python -m benchmarks.shape_activity [--split dev|heldout] [--seeds 20] [--markdown FILE] [--plot PNG]

Each sequence is ``FRAMES`` closed curves of ``LANDMARKS`` landmarks at
equal steps of a Fourier-descriptor curve ``z(s) = e^{is} + sum_k a_k(t) e^{iks}``.
Four kinds, each over the split's seeds (dev 0.., held-out 1000..):

- **stationary**: the shape fluctuates around one mean (the circle):
  ``a_k = f_k`` with ``f_k`` AR(1) (coefficient drawn in ``PHI``) on harmonics
  ``FLUCTUATING`` (5 complex, 10 real dimensions: what a 10-dim PCA holds);
- **drift_alone**: the mean itself drifts slowly and nothing else moves: on
  the same harmonics each coefficient moves with a velocity that is AR(1)
  with coefficient ``DRIFT_PERSISTENCE`` (drawn in 0.9-0.98: it keeps its
  direction for 10-50 frames) and stationary sd ``DRIFT_SPEED`` (drawn) per
  frame, so the mean shape wanders far from where it started;
- **drifting**: the same drift with a fluctuation ``QUIET`` (a fiftieth) as
  large as the stationary kind's, so the drift is the shape's main change;
- **drifting_noisy**: the same drift with the stationary kind's full
  fluctuation, where the fluctuation's unpredictable part dominates
  either model's error.

- **real**: the truth outlines of the robust benchmark's 17 real structures
  (AAL putamen, caudate, thalamus, hippocampus on Colin27, two slicing
  axes, and the Colin27 ventricles), slice by slice where the structure
  holds at least ``MIN_PX`` pixels: real shape sequences, not tracks.

Reported per kind: the one-step modelling error of ASM and NSSA (10-dim
PCA, AR(1) per coefficient, :mod:`pfseg.sysid.shapes`; in sample: each
model fitted and measured on the same sequence, the held-out split only
draws other sequences), their ratio per sequence (mean, and the least
favourable to NSSA: the smallest ratio, for the stationary kind the one
furthest from 1), and for the drifting kinds the ratio a drift without any
fluctuation would give, ``1 / (1 - rho^2)``: keeping the last shape errs
by the velocity, continuing it by its innovation (an idealised ceiling:
ASM's fitted AR near 1 and NSSA's equal to rho).

With ``--plot``, also the **fluctuation sweep**: the same drifts (same seeds,
so the same draws) with the fluctuation scaled by each of ``SWEEP_SCALES``,
the ratio plotted against ``F / I``, ``F = 2 sd_f^2 (1 - phi)`` the
expected squared one-frame change of the fluctuation and
``I = sd_v^2 (1 - rho^2)`` that of the drift velocity's innovation (what
NSSA cannot foresee of the drift): where NSSA's advantage ends.
"""

from __future__ import annotations

import numpy as np

from pfseg.sysid.shapes import shape_models

from .markdown import emit, split_parser

LANDMARKS, FRAMES = 64, 150
FLUCTUATING = (-3, -2, 2, 3, 4)
PHI = (0.5, 0.9)  # the fluctuation's AR(1) coefficient, drawn
AMPLITUDE = (0.03, 0.06)  # stationary sd of each fluctuating coefficient, drawn
DRIFT_SPEED = (0.002, 0.004)  # stationary sd of each drifting coefficient's velocity per frame, drawn
QUIET = 0.02  # kind drifting: the fluctuation's amplitude times this
# the drift velocity's AR(1) coefficient, drawn: the mean moves on in one direction for 10-50 frames; with no
# fluctuation the ratio ASM / NSSA is about 1 / (1 - rho^2) (5 to 25), the one-step error of keeping the last
# shape over that of continuing its velocity
DRIFT_PERSISTENCE = (0.9, 0.98)
SPLITS = {"dev": 0, "heldout": 1000}
MIN_PX = 20  # real structures: the slices where the truth holds at least this many pixels
KINDS = ("stationary", "drift_alone", "drifting", "drifting_noisy")
# the fluctuation's amplitude per kind, times the drawn AMPLITUDE
FLUCTUATION_SCALE = {"stationary": 1.0, "drift_alone": 0.0, "drifting": QUIET, "drifting_noisy": 1.0}
# fluctuation sweep: the drifts of drift_alone with the fluctuation scaled by each of these
SWEEP_SCALES = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
GAIN_BAR = 5.0  # the ratio the issue asked of NSSA under a drift, drawn as a line on the sweep's plot


def fourier_shapes(coefficients, landmarks=LANDMARKS):
    """(T, landmarks, 2) landmarks (row, column) of curves ``e^{is} + sum_k a_k e^{iks}``; ``coefficients`` {k: (T,)}."""
    s = 2 * np.pi * np.arange(landmarks) / landmarks
    T = len(next(iter(coefficients.values())))
    z = np.tile(np.exp(1j * s), (T, 1))
    for k, a in coefficients.items():
        z = z + np.asarray(a)[:, None] * np.exp(1j * k * s)[None, :]
    return np.stack([z.imag, z.real], axis=2)


def _complex_normal(rng, size, sd):
    return (rng.standard_normal(size) + 1j * rng.standard_normal(size)) * sd / np.sqrt(2)


def _ar1(rng, frames, phi, sd):
    """A complex AR(1) series of stationary sd ``sd``, started in its stationary law."""
    x = np.empty(frames, complex)
    x[0] = _complex_normal(rng, None, sd)
    e = _complex_normal(rng, frames, sd * np.sqrt(1 - phi**2))
    for t in range(1, frames):
        x[t] = phi * x[t - 1] + e[t]
    return x


def make_sequence(kind, seed, frames=FRAMES, scale=None):
    """(landmarks (T, M, 2), drawn parameters) of one sequence of ``kind``.

    ``scale`` overrides the kind's fluctuation scale (the sweep); the draws
    do not depend on it, so one seed gives the same drift at every scale.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    rng = np.random.default_rng(seed)
    phi, amp = rng.uniform(*PHI), rng.uniform(*AMPLITUDE)
    amp *= FLUCTUATION_SCALE[kind] if scale is None else scale
    coef = {k: _ar1(rng, frames, phi, amp) for k in FLUCTUATING}
    params = {"kind": kind, "phi": phi, "amplitude": amp}
    if kind != "stationary":
        speed, rho = rng.uniform(*DRIFT_SPEED), rng.uniform(*DRIFT_PERSISTENCE)
        for k in FLUCTUATING:
            coef[k] = coef[k] + np.cumsum(_ar1(rng, frames, rho, speed))
        change = 2 * amp**2 * (1 - phi)  # E|f_t - f_{t-1}|^2 of the AR(1) fluctuation
        innovation = speed**2 * (1 - rho**2)  # E|e_t|^2 of the drift velocity
        params.update(drift_speed=speed, drift_persistence=rho, fluctuation_over_innovation=change / innovation)
    return fourier_shapes(coef), params


def real_sequences():
    """(case, landmarks (T, M, 2)) of each real structure's truth outlines, slices where it is at least MIN_PX."""
    from pfseg.sysid.contours import contour_sequence

    from .anatomy import real_case_names
    from .cases import load_case

    for case in real_case_names():
        _, truth, _ = load_case(case)
        keep = [t for t in range(len(truth)) if truth[t].sum() >= MIN_PX]
        yield case, contour_sequence(truth[keep]).points


def _row(params, points):
    r = shape_models(points)
    return {**params, "asm": r["asm"]["error"], "nssa": r["nssa"]["error"], "ratio": r["asm_over_nssa"]}


def run(split, n_seeds, real=True):
    rows = []
    for kind in KINDS:
        for i in range(n_seeds):
            points, params = make_sequence(kind, SPLITS[split] + i)
            rows.append(_row(params, points))
    if real:
        rows += [_row({"kind": "real", "case": case}, points) for case, points in real_sequences()]
    return rows


def sweep(split, n_seeds, scales=SWEEP_SCALES):
    """Rows of the drift_alone sequences with the fluctuation scaled by each of ``scales``."""
    rows = []
    for scale in scales:
        for i in range(n_seeds):
            points, params = make_sequence("drift_alone", SPLITS[split] + i, scale=scale)
            rows.append(_row({**params, "scale": scale}, points))
    return rows


def sweep_markdown(rows):
    lines = [
        "fluctuation sweep: the drift_alone sequences with the fluctuation scaled (1 = the stationary kind's)",
        "",
        f"| fluctuation scale | F / I, median | ratio, mean | ratio, smallest | sequences at {GAIN_BAR:g}x or more |",
        "|---|---|---|---|---|",
    ]
    for scale in sorted({r["scale"] for r in rows}):
        g = [r for r in rows if r["scale"] == scale]
        ratio = np.array([r["ratio"] for r in g])
        share = np.median([r["fluctuation_over_innovation"] for r in g])
        lines.append(
            f"| {scale:g} | {share:.3g} | {ratio.mean():.2f} | {ratio.min():.2f} "
            f"| {int((ratio >= GAIN_BAR).sum())} of {len(g)} |"
        )
    return "\n".join(lines) + "\n"


def plot_sweep(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    share = np.array([r["fluctuation_over_innovation"] for r in rows])
    ratio = np.array([r["ratio"] for r in rows])
    rho = np.array([r["drift_persistence"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4))
    # no fluctuation (F = 0) is drawn at the left edge of the log axis
    floor = max(share[share > 0].min() / 3, 1e-6) if np.any(share > 0) else 1e-6
    dots = ax.scatter(np.maximum(share, floor), ratio, c=rho, s=14, cmap="viridis")
    ax.axhline(GAIN_BAR, color="k", ls=":", lw=1)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("F / I: the fluctuation's one-frame change over the drift's innovation (left edge: F = 0)")
    ax.set_ylabel("ASM error / NSSA error")
    ax.set_title("NSSA against ASM under a slow drift of the mean shape")
    fig.colorbar(dots, ax=ax, label="drift velocity's AR coefficient rho")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _named(row) -> str:
    """`` (case)`` for a real structure's row, nothing for a synthetic sequence's."""
    return f" ({row['case']})" if "case" in row else ""


def _pure_drift_ratio(rows):
    """The ratio ASM / NSSA a drift without fluctuation would give (1 / (1 - rho^2)), mean over ``rows``."""
    rho = [r["drift_persistence"] for r in rows if "drift_persistence" in r]
    return f"{np.mean([1 / (1 - p**2) for p in rho]):.2f}" if rho else ""


def markdown(rows, split):
    lines = [
        f"split {split}; one-step modelling error (squared full Procrustes distance, mean over frames); "
        "ratio = ASM / NSSA per sequence",
        "",
        "| sequences | n | ASM | NSSA | ratio, mean | ratio, least favourable to NSSA | ratio, largest "
        "| NSSA lower on | 1 / (1 - rho^2), mean |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for kind in (*KINDS, "real"):
        g = [r for r in rows if r["kind"] == kind]
        if not g:
            continue
        ratio = np.array([r["ratio"] for r in g])
        worst = ratio.min() if kind != "stationary" else ratio[np.argmax(np.abs(np.log(ratio)))]
        lines.append(
            f"| {kind} | {len(g)} | {np.mean([r['asm'] for r in g]):.2e} | {np.mean([r['nssa'] for r in g]):.2e} "
            f"| {ratio.mean():.2f} | {worst:.2f} | {ratio.max():.2f}{_named(g[int(np.argmax(ratio))])} "
            f"| {int((ratio > 1).sum())} of {len(g)} | {_pure_drift_ratio(g)} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = split_parser(__doc__, SPLITS)
    p.add_argument("--no-real", action="store_true", help="leave out the real structures' truth outlines")
    p.add_argument("--plot", help="also run the fluctuation sweep, its table added, its plot written here")
    args = p.parse_args(argv)
    text = markdown(run(args.split, args.seeds, real=not args.no_real), args.split)
    if args.plot:
        rows = sweep(args.split, args.seeds)
        text += "\n" + sweep_markdown(rows)
        plot_sweep(rows, args.plot)
    emit(text, args.markdown)


if __name__ == "__main__":
    main()
