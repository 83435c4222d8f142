"""PF-MT on a temperature field seen by failing sensors, against full-dimension PFs (`make bench-pfmt`).

    python -m benchmarks.sensor_field [--split dev|heldout] [--runs 100] [--particles 50]
                                      [--markdown FILE] [--json FILE] [--plot FILE]
                                      [--sweep 25,50,100,200,400 --sweep-plot FILE]

The field: temperatures at ``NODES`` = 10 sensor nodes on a line, written
on an orthonormal cosine basis (coefficient 0 the common mode, the others
ever finer ripples), so the state is 10-dimensional.  It is a random walk
whose step has variance ``DELTA_S`` = 10 in the common mode and
``DELTA_R`` = 1 in each of the 9 others: most of the change is in one
dimension (the slides' Dim(X_t) = 10, K = 1).  Every node's sensor reads
its temperature with noise ``SIGMA_OBS`` = 1, and fails independently
with probability ``FAIL`` = 0.1 per step, reading then with noise
``SIGMA_FAIL`` = 10: the observation likelihood is a product of
two-component mixtures, multimodal wherever failed readings disagree with
the others.

Every filter runs with N particles (50) on the same ``--runs``
independently simulated sequences of ``STEPS`` = 30 steps; the split's
seeds (dev 0.., held-out 1000..) seed the simulations; every filter's
draws come from a generator seeded by ``(seed, 1)``, a stream apart from
the simulation's, the same for every filter (the same initial particles).  Filters:

- ``pfmt``: PF-MT, the common mode sampled and the 9 ripples mode-tracked
  (``GRADIENT_STEPS`` preconditioned gradient steps from their prior mean);
- ``pf_eis``: the same split, the ripples *sampled* from a Gaussian at that
  mode (its Gauss-Newton covariance) and corrected by its density;
- ``bootstrap``: all 10 dimensions sampled from the dynamics;
- ``auxiliary``: Pitt & Shephard's auxiliary PF on all 10 dimensions
  (first-stage weights from each particle's predictive likelihood: the
  likelihood at its predicted mean with the step's spread added to every
  sensor's noise);
- ``pf_k``: the common mode only, the ripples left at their prior mean;
- ``bootstrap_5n``: the bootstrap filter with 5 N particles;
- ``oracle``: not a competitor, a floor: the Kalman filter told which
  sensors failed (exact given that).

Reported: per filter, the RMSE of the weighted mean against the true field
(over nodes and steps, one value per run), its mean over runs with the
standard error, the worst run, and seconds per run as a ratio of PF-MT's.

``--sweep`` runs every filter again at each of several particle counts on
the same sequences and tabulates mean RMSE against N and against seconds
per run as a ratio of PF-MT's at ``--particles``: whether PF-MT's lead
holds as N grows, and what a full-dimension PF must spend to match it.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import numpy as np

from pfseg.smc import RESAMPLING, Weights
from pfseg.smc.pfmt import (
    GradientSteps,
    LinearGaussianDynamics,
    PFMTModel,
    ResidualMove,
    pfmt_filter,
    prior_mean,
)

from .markdown import emit, include

NODES = 10
DELTA_S, DELTA_R = 10.0, 1.0  # step variances of the common mode and of each ripple
SIGMA_OBS, SIGMA_FAIL, FAIL = 1.0, 10.0, 0.1
STEPS = 30
# mode tracking of the ripples: for the working sensors' Gaussian term the preconditioned step
# 1 / (1 + DELTA_R / SIGMA_OBS^2) reaches the mode at once; a few more follow the failures' reweighting
STEP_SIZE = 1.0 / (1.0 + DELTA_R / SIGMA_OBS**2)
GRADIENT_STEPS = 5
SPLITS = {"dev": 0, "heldout": 1000}
FILTER_STREAM = 1  # the filters draw from the stream (seed, 1), the simulation from seed
FILTERS = ("pfmt", "pf_eis", "bootstrap", "auxiliary", "pf_k", "bootstrap_5n", "oracle")
MORE = 5  # bootstrap_5n: the bootstrap filter with this many times the particles (0.6x PF-MT's time, measured)


def cosine_basis(n=NODES):
    """(n, n) orthonormal DCT-II basis, column k the k-th cosine (column 0 constant)."""
    i = np.arange(n)
    U = np.cos(np.pi * (i[:, None] + 0.5) * i[None, :] / n)
    return U / np.linalg.norm(U, axis=0)


U = cosine_basis()


@dataclass(frozen=True)
class Sequence:
    coefficients: np.ndarray  # (T, NODES) true state
    readings: np.ndarray  # (T, NODES)
    failed: np.ndarray  # (T, NODES) bool


def simulate(seed) -> Sequence:
    rng = np.random.default_rng(seed)
    std = np.sqrt(np.r_[DELTA_S, np.full(NODES - 1, DELTA_R)])
    start = rng.standard_normal((1, NODES))  # the filters' prior at t = 0 too
    z = np.cumsum(np.r_[start, rng.standard_normal((STEPS - 1, NODES)) * std], axis=0)
    failed = rng.uniform(size=(STEPS, NODES)) < FAIL
    noise = rng.standard_normal((STEPS, NODES)) * np.where(failed, SIGMA_FAIL, SIGMA_OBS)
    return Sequence(z, z @ U.T + noise, failed)


def _components(y, x):
    """(N, NODES) log of each sensor's working and failed terms at the states ``x`` (N, NODES)."""
    e = y[None, :] - x @ U.T
    ok = np.log1p(-FAIL) - 0.5 * (e / SIGMA_OBS) ** 2 - np.log(SIGMA_OBS * np.sqrt(2 * np.pi))
    bad = np.log(FAIL) - 0.5 * (e / SIGMA_FAIL) ** 2 - np.log(SIGMA_FAIL * np.sqrt(2 * np.pi))
    return e, ok, bad


def log_likelihood(t, y, x):
    _, ok, bad = _components(y, x)
    return np.logaddexp(ok, bad).sum(axis=1)


def _precisions(y, x):
    """(residual e, per-sensor precision weight): the responsibilities of the two terms over their variances."""
    e, ok, bad = _components(y, x)
    r = np.exp(ok - np.logaddexp(ok, bad))
    return e, r / SIGMA_OBS**2 + (1 - r) / SIGMA_FAIL**2


def grad_log_likelihood(t, y, x):
    """(N, NODES) gradient of the log-likelihood in the coefficients."""
    e, w = _precisions(y, x)
    return (w * e) @ U


DYNAMICS = LinearGaussianDynamics(np.eye(NODES), np.diag(np.r_[DELTA_S, np.full(NODES - 1, DELTA_R)]), (0,))
FULL = LinearGaussianDynamics(DYNAMICS.A, DYNAMICS.Q, np.arange(NODES))
MODE_TRACKING = GradientSteps(grad_log_likelihood, steps=GRADIENT_STEPS, step_size=STEP_SIZE)


def laplace_residual(t, y, x_prev, x_s, dynamics, rng) -> ResidualMove:
    """PF-EIS's residual step: a draw from a Gaussian at the mode, with the Gauss-Newton covariance there."""
    mode = MODE_TRACKING(t, y, x_prev, x_s, dynamics, rng).x_r
    _, w = _precisions(y, dynamics.assemble(x_s, mode))
    Ur = U[:, dynamics.residual]
    p_inv = np.linalg.inv(dynamics.residual_cov)
    precision = p_inv[None] + np.einsum("jr,nj,js->nrs", Ur, w, Ur)  # (N, R, R)
    chol = np.linalg.cholesky(np.linalg.inv(precision))
    z = rng.standard_normal(mode.shape)
    draws = mode + np.einsum("nrs,ns->nr", chol, z)
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    log_q = -0.5 * ((z**2).sum(axis=1) + log_det + mode.shape[1] * np.log(2 * np.pi))
    return ResidualMove(draws, log_q)


def _predictive_log_likelihood(y, mu):
    """(N,) ``log p(y | mu)`` with the step's spread added to each sensor's noise: the auxiliary PF's first stage.

    A sensor's reading given the last state, with its coefficient step
    marginalised: each mixture term's variance grows by ``(U Q U^T)_jj``
    (the correlation between sensors through the common step is left out).
    """
    e = y[None, :] - mu @ U.T
    spread = np.diag(U @ DYNAMICS.Q @ U.T)
    terms = []
    for p_term, sigma in ((1.0 - FAIL, SIGMA_OBS), (FAIL, SIGMA_FAIL)):
        var = sigma**2 + spread
        terms.append(np.log(p_term) - 0.5 * e**2 / var - 0.5 * np.log(2 * np.pi * var))
    return np.logaddexp(*terms).sum(axis=1)


def auxiliary_pf(ys, x0, rng):
    """Pitt & Shephard's auxiliary PF on the full state, first stage by the predictive likelihood; (T, d) means."""
    x, lw = x0, log_likelihood(0, ys[0], x0)
    means = [Weights(lw).W @ x]
    chol = np.linalg.cholesky(DYNAMICS.Q)
    for t in range(1, len(ys)):
        mu = DYNAMICS.predicted(x)
        look = _predictive_log_likelihood(ys[t], mu)
        a = RESAMPLING["systematic"](Weights(lw + look).W, len(x), rng)
        x = mu[a] + rng.standard_normal(x.shape) @ chol.T
        lw = log_likelihood(t, ys[t], x) - look[a]
        means.append(Weights(lw).W @ x)
    return np.array(means)


def oracle_kalman(seq: Sequence):
    """(T, d) means of the Kalman filter told which sensors failed: the exact filter given that, a floor."""
    m, P = np.zeros(NODES), np.eye(NODES)
    means = []
    for t, y in enumerate(seq.readings):
        if t > 0:
            m, P = DYNAMICS.A @ m, DYNAMICS.A @ P @ DYNAMICS.A.T + DYNAMICS.Q
        R = np.diag(np.where(seq.failed[t], SIGMA_FAIL, SIGMA_OBS) ** 2)
        K = P @ U.T @ np.linalg.inv(U @ P @ U.T + R)
        m, P = m + K @ (y - U @ m), (np.eye(NODES) - K @ U) @ P
        means.append(m)
    return np.array(means)


def run_filter(name, seq: Sequence, n, seed):
    """(T, NODES) weighted means of filter ``name`` on one sequence, and its seconds.

    The filters' generator is seeded from ``(seed, 1)``, never ``seed``
    alone: the simulation's own generator would hand the first particle
    the true starting state.
    """
    rng = np.random.default_rng([seed, FILTER_STREAM])
    n = n * MORE if name == "bootstrap_5n" else n
    x0 = rng.standard_normal((n, NODES))
    t0 = time.perf_counter()
    if name == "oracle":
        means = oracle_kalman(seq)
    elif name == "auxiliary":
        means = auxiliary_pf(seq.readings, x0, rng)
    else:
        dynamics, step = {
            "pfmt": (DYNAMICS, MODE_TRACKING),
            "pf_eis": (DYNAMICS, laplace_residual),
            "bootstrap": (FULL, prior_mean),
            "bootstrap_5n": (FULL, prior_mean),
            "pf_k": (DYNAMICS, prior_mean),
        }[name]
        means = pfmt_filter(PFMTModel(dynamics, log_likelihood), seq.readings, x0, rng, step=step).means()
    return means, time.perf_counter() - t0


def run(split, runs, n):
    """Per filter: per-run RMSE (runs,), per-step RMSE (T,) over the runs, seconds per run (runs,)."""
    out = {f: {"rmse": [], "sq_steps": np.zeros(STEPS), "seconds": []} for f in FILTERS}
    for r in range(runs):
        seed = SPLITS[split] + r
        seq = simulate(seed)
        for f in FILTERS:
            means, sec = run_filter(f, seq, n, seed)
            sq = ((means - seq.coefficients) ** 2).mean(axis=1)  # the basis is orthonormal: nodes' RMSE too
            out[f]["rmse"].append(float(np.sqrt(sq.mean())))
            out[f]["sq_steps"] += sq / runs
            out[f]["seconds"].append(sec)
    return {
        f: {"rmse": v["rmse"], "rmse_steps": np.sqrt(v["sq_steps"]).tolist(), "seconds": v["seconds"]}
        for f, v in out.items()
    }


def summary(results):
    base = np.array(results["pfmt"]["seconds"])
    rows = {}
    for f, v in results.items():
        e = np.array(v["rmse"])
        rows[f] = {
            "mean": float(e.mean()),
            "se": float(e.std(ddof=1) / np.sqrt(len(e))),
            "worst": float(e.max()),
            "wins_pfmt": float(np.mean(np.array(results["pfmt"]["rmse"]) < e)),
            "time": float(np.mean(np.array(v["seconds"]) / base)),
        }
    return rows


def markdown(results, split, runs, n):
    s = summary(results)
    lines = [
        f"split {split}, {runs} runs of {STEPS} steps, N = {n}; RMSE of the weighted mean against the true field "
        "(per run over nodes and steps); PF-MT better: share of runs where PF-MT's RMSE is lower; "
        "time: seconds per run / PF-MT's, same process",
        "",
        "| filter | mean RMSE (se) | worst run | PF-MT better | time |",
        "|---|---|---|---|---|",
    ]
    for f, r in s.items():
        better = "" if f in ("pfmt", "oracle") else f"{r['wins_pfmt']:.0%}"
        lines.append(f"| {f} | {r['mean']:.3f} ({r['se']:.3f}) | {r['worst']:.3f} | {better} | {r['time']:.2f}x |")
    return "\n".join(lines) + "\n"


def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for f, v in results.items():
        style = {"lw": 2.5} if f == "pfmt" else {"ls": ":", "color": "k"} if f == "oracle" else {"lw": 1}
        ax.plot(np.arange(STEPS), v["rmse_steps"], label=f, **style)
    ax.set_xlabel("step")
    ax.set_ylabel("RMSE over the runs")
    ax.set_title(f"temperature field, {NODES} nodes, K = 1")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def sweep(split, runs, sizes):
    """{N: summary rows (mean RMSE, se, worst, seconds per run)} of every filter at each particle count."""
    out = {}
    for n in sizes:
        results = run(split, runs, n)
        rows = summary(results)
        for f, v in results.items():
            rows[f]["seconds"] = float(np.mean(v["seconds"]))
        out[n] = rows
    return out


def sweep_markdown(table, reference):
    """Mean RMSE (se) per filter and N, and seconds per run over PF-MT's at N = ``reference``."""
    sizes = sorted(table)
    base = table[reference]["pfmt"]["seconds"] if reference in table else table[sizes[0]]["pfmt"]["seconds"]
    head = " | ".join(f"N = {n}" for n in sizes)
    lines = [
        f"particle counts: mean RMSE (se) over the runs; in brackets seconds per run over PF-MT's at N = {reference}",
        "",
        f"| filter | {head} |",
        "|---|" + "---|" * len(sizes),
    ]
    for f in FILTERS:
        if f == "oracle":
            continue
        cells = [
            f"{table[n][f]['mean']:.3f} ({table[n][f]['se']:.3f}) [{table[n][f]['seconds'] / base:.2f}x]" for n in sizes
        ]
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    lines.append(
        f"| oracle | {table[sizes[0]]['oracle']['mean']:.3f} (exact given the failures) |" + " |" * (len(sizes) - 1)
    )
    return "\n".join(lines) + "\n"


def plot_sweep(table, reference, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    sizes = sorted(table)
    base = table[reference]["pfmt"]["seconds"] if reference in table else table[sizes[0]]["pfmt"]["seconds"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for f in FILTERS:
        if f == "oracle":
            continue
        style = {"lw": 2.5} if f == "pfmt" else {"lw": 1}
        rmse = [table[n][f]["mean"] for n in sizes]
        axes[0].plot(sizes, rmse, marker="o", label=f, **style)
        axes[1].plot([table[n][f]["seconds"] / base for n in sizes], rmse, marker="o", label=f, **style)
    for ax in axes:
        ax.axhline(table[sizes[0]]["oracle"]["mean"], color="k", ls=":", lw=1, label="oracle")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.xaxis.set_major_formatter(ScalarFormatter())
    axes[0].set_xticks(sizes)
    axes[1].set_xticks([0.25, 0.5, 1, 2, 4, 8])
    axes[0].set_xlabel("particles N (bootstrap_5n: 5 N)")
    axes[1].set_xlabel(f"seconds per run / PF-MT's at N = {reference}")
    axes[0].set_ylabel("mean RMSE over the runs")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"temperature field, {NODES} nodes, K = 1: accuracy against particles and time")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--split", choices=list(SPLITS), default="heldout")
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--particles", type=int, default=50)
    p.add_argument("--markdown")
    p.add_argument("--json")
    p.add_argument("--plot")
    p.add_argument("--sweep", help="comma-separated particle counts to run every filter at, e.g. 25,50,100,200,400")
    p.add_argument("--sweep-plot", help="with --sweep: the plot of RMSE against N and against time")
    args = p.parse_args(argv)
    results = run(args.split, args.runs, args.particles)
    emit(markdown(results, args.split, args.runs, args.particles), args.markdown)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f)
    if args.plot:
        plot(results, args.plot)
    if args.sweep:
        table = sweep(args.split, args.runs, [int(n) for n in args.sweep.split(",")])
        text = sweep_markdown(table, args.particles)
        print(text)
        if args.markdown:
            with open(args.markdown, "a", encoding="utf-8") as f:
                f.write("\n" + text)
            include(args.markdown)  # the block of the docs holds the sweep too
        if args.sweep_plot:
            plot_sweep(table, args.particles, args.sweep_plot)


if __name__ == "__main__":
    main()
