"""``report.html``: the page a person opens after a run, self-contained and readable offline.

One file: inline CSS, every picture a PNG embedded as a ``data:`` URI, no
script and no reference outside the page (a batch's index links only to
each case's own page, relative to it).  Built from the stage's report (the
same dict as ``report.json``), the frames and the masks in memory.

Each plot is a ``<figure>`` whose ``data-quantity`` names what it shows, so
a test (or a script) can find the plot of a quantity.
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import numpy as np

from .overview import crop_window, draw_outlines
from .plots import _pyplot, k_figure, psd_figure

# suspect frames shown as thumbnails (the rest are listed by number)
MAX_THUMBNAILS = 24
THUMBNAIL_INCHES = 1.9
PLOT_SIZE = (7.5, 2.6)

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1.5em auto; max-width: 72em;
       padding: 0 1em; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.15em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { padding: 0.2em 0.8em; text-align: left;
       border-bottom: 1px solid #eee; vertical-align: top; }
th { background: #f5f5f7; } .status-complete, .status-ok, .status-skipped { color: #1a7f37; font-weight: 600; }
.status-lost, .status-failed { color: #b42318; font-weight: 600; } .warn { color: #9a6700; }
figure { margin: 0.6em 0; } figcaption { font-size: 0.85em; color: #555; } img { max-width: 100%; }
.thumbs { display: flex; flex-wrap: wrap; gap: 0.6em; } .thumbs figure { margin: 0; width: 11em; }
code { background: #f5f5f7; padding: 0 0.25em; }
"""


@dataclass(frozen=True)
class PageInputs:
    """What one stage's page is built from.

    ``report`` is the stage's report (track or smooth layout); ``frames``
    indexable by frame, each (M, N) in [0, 1]; ``masks`` (T, M, N) bool, the
    track's (the suspect frames are the track's, so are their thumbnails);
    ``overview`` the path of the stage's ``overview.png``; ``tracked`` the
    track's report when this page is a smooth's or a run's (its per-frame
    confidence and ESS); ``smooth`` a smooth report (this page's, or a
    run's smooth stage); ``sysid`` a sysid report.
    """

    report: dict
    frames: object = None
    masks: np.ndarray | None = None
    overview: Path | None = None
    tracked: dict | None = None
    smooth: dict | None = None
    sysid: dict | None = None
    root: Path | None = None  # the page's folder, where the links of a labelled page start (else the overview's)
    links: str = ""  # a run's stage folder whose objects' pages a labelled page links


def write_html_report(path: Path, inputs: PageInputs, title: str) -> str | None:
    """Write the page of :class:`PageInputs` to ``path``; None, or why it could not be made.

    A page that cannot be drawn (a figure that fails) must not cost the run
    whose outputs it shows: the caller records the message as a warning.
    """
    try:
        path.write_text(page(inputs, title), encoding="utf-8")
    except Exception as exc:  # any drawing failure: the track itself is fine
        path.unlink(missing_ok=True)
        return f"report.html not written: {type(exc).__name__}: {exc}"
    return None


def page(inputs: PageInputs, title: str) -> str:
    """The whole page as a string."""
    report = inputs.report
    labelled = len(report.get("labels") or ()) > 1  # several objects, each with its own page
    own = report if report.get("stage") == "track" and not labelled else None
    track = inputs.tracked if inputs.tracked is not None else own
    sections = [_run_table(report, track), _status(report, track)]
    if inputs.overview is not None and Path(inputs.overview).is_file():
        sections.append(_section("Overview", _image(Path(inputs.overview).read_bytes(), "overview", "overview")))
    if labelled:
        root = inputs.root if inputs.root is not None else Path(str(inputs.overview)).parent
        sections.append(_section("Objects", _objects_table(report["labels"], Path(root), inputs.links)))
    if track is not None:
        sections.append(_section("Per frame", _track_plots(track)))
        sections.append(_section("Suspect frames", _suspects(track, inputs.frames, inputs.masks)))
    if inputs.smooth is not None:
        sections.append(_section("Smoothing", _smooth_plot(inputs.smooth)))
    if inputs.sysid is not None:
        sections.append(_section("Deformation (sysid)", _sysid(inputs.sysid)))
    return _document(title, "".join(sections))


def _objects_table(labels: list, root: Path, stage: str) -> str:
    """A row per object of a labelled output: its colour, value, name, key frames, status, and its page."""
    head = "".join(f"<th>{h}</th>" for h in ("", "value", "name", "key frames", "status", "mean confidence",
                                              "suspect frames", "page"))  # fmt: skip
    rows = []
    for lab in labels:
        folder = f"{stage}/{lab['folder']}" if stage else lab["folder"]
        href = html.escape("./" + quote(folder) + "/report.html")
        link = f'<a href="{href}">report</a>' if (root / folder / "report.html").is_file() else ""
        r, g, b = lab["colour"]
        swatch = f'<span style="display:inline-block;width:1em;height:1em;background:rgb({r},{g},{b})"></span>'
        conf = lab.get("mean_confidence")
        cells = [swatch, html.escape(str(lab["value"])), html.escape(str(lab["name"])),
                 _frame_list(lab.get("key_frames") or []), html.escape(str(lab.get("status", ""))),
                 "" if conf is None else html.escape(str(conf)), _frame_list(lab.get("suspect_frames") or []), link]  # fmt: skip
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def _document(title: str, body: str) -> str:
    t = html.escape(title)
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{t}</title>'
        f"<style>{CSS}</style></head>\n<body><h1>{t}</h1>\n{body}</body></html>\n"
    )


def _section(heading: str, content: str) -> str:
    return f"<section><h2>{html.escape(heading)}</h2>\n{content}</section>\n"


def _rows(pairs) -> str:
    cells = "".join(f"<tr><th>{html.escape(k)}</th><td>{v}</td></tr>" for k, v in pairs)
    return f"<table>{cells}</table>"


def _code(value) -> str:
    return f"<code>{html.escape(str(value))}</code>"


def _run_table(report: dict, track: dict | None) -> str:
    """What was run: input, method, config hash, seed, pfseg version, command."""
    source = track if track is not None else report
    described = source.get("input") or {}
    pairs = [
        ("stage", html.escape(str(report.get("stage", "")))),
        ("input", _code(described.get("path", ""))),
        ("input kind", html.escape(f"{described.get('kind', '')}, {described.get('n_frames', '')} frames of "
                                   f"{' x '.join(str(s) for s in described.get('frame_shape', []))} px")),
        ("method", html.escape(str(source.get("method", "")))),
        ("config hash", _code(source.get("config_hash", ""))),
        ("seed", html.escape(str(report.get("seed", source.get("seed", ""))))),
        ("key frames", html.escape(", ".join(str(k) for k in (source.get("init") or {}).get("key_frames", [])))),
        ("pfseg version", html.escape(str(report.get("pfseg_version", "")))),
        ("command", _code(report.get("command", ""))),
    ]  # fmt: skip
    return _section("What was run", _rows(pairs))


def _frame_list(frames) -> str:
    return html.escape(", ".join(str(t) for t in frames)) if frames else "none"


def _status(report: dict, track: dict | None) -> str:
    source = track if track is not None else report
    status = str(source.get("status", report.get("status", "")))
    pairs = [
        ("status", f'<span class="status-{html.escape(status)}">{html.escape(status)}</span>'),
        ("lost frames (empty mask)", _frame_list(source.get("lost_frames", []))),
        ("object seen in frames", "-".join(str(t) for t in source["extent"]) if source.get("extent") else "none"),
        ("ended (empty beyond the outlined frames)", _frame_list(source.get("ended_frames", []))),
        ("suspect frames", _frame_list(source.get("suspect_frames", []))),
    ]
    warnings = [*(source.get("warnings") or []), *((report.get("warnings") or []) if report is not source else [])]
    for w in dict.fromkeys(warnings):
        pairs.append(("warning", f'<span class="warn">{html.escape(str(w))}</span>'))
    return _section("Status", _rows(pairs))


def _image(png: bytes, alt: str, quantity: str, caption: str = "") -> str:
    data = base64.b64encode(png).decode("ascii")
    cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
    return (
        f'<figure data-quantity="{html.escape(quantity)}"><img alt="{html.escape(alt)}" '
        f'src="data:image/png;base64,{data}">{cap}</figure>\n'
    )


def _png(fig, dpi=100) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    _pyplot().close(fig)
    return buf.getvalue()


def _series(frames: list, key: str):
    """(indices, values) of the frames that record ``key`` (a number)."""
    pairs = [(f["index"], f[key]) for f in frames if isinstance(f.get(key), (int, float))]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def _plot(frames, series, ylabel, title, suspect=(), twin=None, ylim=None):
    """One per-frame line plot: ``series`` [(key, label, colour)], suspect frames marked on the first."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=PLOT_SIZE)
    for key, label, colour in series:
        t, y = _series(frames, key)
        ax.plot(t, y, "-", lw=1.2, color=colour, label=label)
    if suspect:
        t, y = _series(frames, series[0][0])
        marked = [(a, b) for a, b in zip(t, y) if a in set(suspect)]
        if marked:
            ax.plot(*zip(*marked), "o", ms=5, mfc="none", color="tab:red", label="suspect frame")
    if twin is not None:
        key, label, colour = twin
        other = ax.twinx()
        t, y = _series(frames, key)
        other.plot(t, y, "--", lw=1.0, color=colour, label=label)
        other.set_ylabel(label, color=colour)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _png(fig)


def _track_plots(track: dict) -> str:
    """Area (px, and mm^2), confidence with the suspect frames, ESS and distinct modes, as far as recorded."""
    frames, suspect = track.get("frames", []), track.get("suspect_frames", [])
    out = []
    twin = ("area_mm2", "area (mm^2)", "tab:grey") if any("area_mm2" in f for f in frames) else None
    out.append(_image(_plot(frames, [("area_px", "area (pixels)", "tab:blue")], "area (pixels)",
                            "region area per frame", twin=twin), "area per frame", "area"))  # fmt: skip
    if _series(frames, "confidence")[0]:
        png = _plot(frames, [("confidence", "confidence", "tab:green")], "confidence (0-1)",
                    "confidence per frame; suspect frames circled", suspect)  # fmt: skip
        out.append(_image(png, "confidence per frame", "confidence"))
    else:
        out.append("<p>This method records no confidence per frame.</p>")
    if _series(frames, "ess")[0] and track.get("method") != "single":  # (single: one contour, ESS 1)
        png = _plot(frames, [("ess", "effective sample size", "tab:purple")], "ESS",
                    "particles: effective sample size and distinct modes", twin=("modes", "distinct modes", "tab:orange"))  # fmt: skip
        out.append(_image(png, "ESS and distinct modes per frame", "ess_modes"))
    if any("frame_modes" in f for f in frames):
        out.append(_frame_modes_plot(frames))
    return "".join(out)


MODE_COLOURS = {"seen": "tab:blue", "absent": "tab:grey", "outlier": "tab:red", "lit": "tab:orange"}


def _frame_modes_plot(frames) -> str:
    """tracker.frame_modes: each mode's posterior share per frame (the key frames are seen)."""
    names = next(list(f["frame_modes"]) for f in frames if "frame_modes" in f)
    shares = [
        {"index": f["index"], **{f"mode_{m}": float(f.get("frame_modes", {m: float(m == "seen")})[m]) for m in names}}
        for f in frames
    ]
    series = [(f"mode_{m}", m, MODE_COLOURS.get(m, "black")) for m in names]
    png = _plot(shares, series, "posterior share", "frame modes: which model explains each frame", ylim=(-0.02, 1.02))
    return _image(png, "frame mode shares per frame", "frame_modes")


def _suspects(track: dict, frames, masks) -> str:
    """A thumbnail of each suspect frame (up to MAX_THUMBNAILS) with its contour and the reasons."""
    suspect = track.get("suspect_frames", [])
    if not suspect:
        return "<p>No frame was flagged as suspect.</p>"
    if frames is None or masks is None:
        return f"<p>Suspect frames: {_frame_list(suspect)}.</p>"
    reasons = {f["index"]: f.get("suspect_reasons", []) for f in track.get("frames", [])}
    thumbs = []
    for t in suspect[:MAX_THUMBNAILS]:
        caption = f"frame {t}: " + (", ".join(str(r) for r in reasons.get(t, [])) or "suspect")
        thumbs.append(_image(_thumbnail(frames, masks, t), f"suspect frame {t}", "suspect_thumbnail", caption))
    more = len(suspect) - MAX_THUMBNAILS
    tail = f"<p>and {more} more: {_frame_list(suspect[MAX_THUMBNAILS:])}.</p>" if more > 0 else ""
    return f'<div class="thumbs">{"".join(thumbs)}</div>{tail}'


def _thumbnail(frames, masks, t: int) -> bytes:
    plt = _pyplot()
    near = masks[max(0, t - 1) : t + 2]  # an empty mask is shown where its neighbours put the object
    rows, cols = crop_window(near, masks.shape[1:])
    picture = np.asarray(frames[t])[rows, cols]
    fig, ax = plt.subplots(figsize=(THUMBNAIL_INCHES, THUMBNAIL_INCHES))
    ax.imshow(picture, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    draw_outlines(ax, np.asarray(masks[t])[rows, cols], "red", 1.0)
    ax.axis("off")
    fig.tight_layout(pad=0.1)
    return _png(fig, dpi=80)


def _smooth_plot(smooth: dict) -> str:
    frames = smooth.get("frames", [])
    # from 0.8 at least: a smoother that changed nothing much should look so, not fill the plot with 0.999
    low = min([0.8, *(f.get("dice_tracked_vs_smoothed", 1.0) - 0.02 for f in frames)])
    png = _plot(frames, [("dice_tracked_vs_smoothed", "Dice (tracked, smoothed)", "tab:blue")], "Dice",
                f"tracked vs smoothed per frame (mean {smooth.get('mean_dice_tracked_vs_smoothed', 0):.3f})",
                ylim=(max(0.0, low), 1.01))  # fmt: skip
    changed = [f["index"] for f in frames if f.get("dice_tracked_vs_smoothed", 1.0) < 0.9]
    note = f"<p>Frames the smoother changed most (Dice below 0.9): {_frame_list(changed)}.</p>"
    return _image(png, "tracked vs smoothed Dice per frame", "dice_tracked_vs_smoothed") + note


def _sysid(sysid: dict) -> str:
    pairs = [("K", html.escape(str(sysid.get("K")))), ("f_min", html.escape(f"{sysid.get('f_min', 0):.4f}")),
             ("changes (frames)", _frame_list(sysid.get("changes", [])))]  # fmt: skip
    out = [_rows(pairs), _image(_png(psd_figure(sysid)), "deformation spectrum", "psd")]
    if sysid.get("k_over_time"):
        out.append(_image(_png(k_figure(sysid)), "K over time", "k_over_time"))
    return "".join(out)


def batch_page(root: Path, rows: list, title: str = "pfseg batch") -> str:
    """``OUT/index.html`` of a batch in ``root``: a row per case, linking the case's ``report.html`` if it has one."""
    head = "".join(f"<th>{h}</th>" for h in ("case", "status", "reason", "frames", "mean confidence",
                                              "suspect frames", "seconds", "page"))  # fmt: skip
    body = []
    for r in rows:
        status = str(r.get("status", ""))
        case_page = Path(root) / str(r.get("output", r.get("id", ""))) / "report.html"
        href = html.escape(f"./{quote(str(r.get('output')))}/report.html")  # an id may hold # ? % or :
        link = f'<a href="{href}">report</a>' if case_page.is_file() else ""
        cells = [html.escape(str(r.get("id", ""))), f'<span class="status-{html.escape(status.replace(" ", "-"))}">'
                 f"{html.escape(status)}</span>", html.escape(str(r.get("reason") or "")),
                 html.escape(str(r.get("frames") if r.get("frames") is not None else "")),
                 html.escape(str(r.get("mean_confidence") if r.get("mean_confidence") is not None else "")),
                 ("" if r.get("suspect_frames") is None else _frame_list(r["suspect_frames"])), html.escape(str(r.get("seconds") or "")), link]  # fmt: skip
        body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    counts: dict = {}
    for r in rows:
        counts[r.get("status")] = counts.get(r.get("status"), 0) + 1
    summary = ", ".join(f"{html.escape(str(k))}: {v}" for k, v in counts.items())
    table = f"<p>{summary}</p><table><tr>{head}</tr>{''.join(body)}</table>"
    return _document(title, _section("Cases", table))
