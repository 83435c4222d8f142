"""report.html and the batch's index.html: self-contained pages holding a plot per listed quantity."""

import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pytest
from skimage import io as skio

from pfseg.io.html_report import MAX_THUMBNAILS, PageInputs, batch_page, page

from ..helpers import moving_disk_sequence, write_png_folder
from ..test_cli import run


class Page(HTMLParser):
    """Every tag with its attributes, the figures' quantities and the text, of one page (fails on bad nesting)."""

    VOID = {"meta", "img", "br", "hr", "input", "link"}

    def __init__(self, text):
        super().__init__()
        self.tags, self.quantities, self.open, self.text = [], [], [], []
        self.feed(text)
        self.close()
        assert not self.open, f"unclosed tags {self.open}"

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag == "figure":
            self.quantities.append(attrs.get("data-quantity"))
        if tag not in self.VOID:
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open[-1] == tag, f"</{tag}> closes {self.open[-1:]}"
        self.open.pop()

    def handle_data(self, data):
        self.text.append(data)


def _tracked(tmp_path, capsys, n_frames, *sets, out="t") -> Path:
    """``pfseg track`` of a small moving disk into ``tmp_path / out`` with ``--set`` items; the output folder."""
    frames, _ = moving_disk_sequence(n_frames=n_frames, shape=(40, 48), noise=0.05)
    write_png_folder(tmp_path / "in", frames)
    argv = ["track", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / out, "-q"]
    code, _, err = run([*argv, *(a for item in sets for a in ("--set", item))], capsys)
    assert code == 0, err
    return tmp_path / out


def check_self_contained(path: Path) -> Page:
    """The page parses, runs no script, loads nothing and links only to pages under its own folder."""
    text = path.read_text(encoding="utf-8")
    parsed = Page(text)
    names = {t for t, _ in parsed.tags}
    assert "script" not in names and "link" not in names and "iframe" not in names
    assert "url(" not in text and "@import" not in text
    for tag, attrs in parsed.tags:
        if "src" in attrs:
            assert attrs["src"].startswith("data:image/png;base64,"), (tag, attrs["src"][:40])
        if "href" in attrs:
            href = attrs["href"]
            assert ":" not in href and not href.startswith("/") and ".." not in href, href
            assert (path.parent / unquote(href)).is_file(), href
    return parsed


def test_track_page_holds_each_plot_and_the_suspect_frames(tmp_path, capsys):
    frames, _ = moving_disk_sequence(n_frames=6, shape=(40, 48), noise=0.05)
    frames[3] = 0.2  # the object vanishes from one frame: a suspect frame
    write_png_folder(tmp_path / "in", frames)
    argv = ["track", tmp_path / "in", "--init", "circle:16,15,8", "-o", tmp_path / "out"]
    code, _, err = run([*argv, "--set", "tracker.n_particles=12", "-q"], capsys)
    assert code == 0, err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["outputs"]["report_html"] == "report.html"
    parsed = check_self_contained(tmp_path / "out" / "report.html")
    assert {"overview", "area", "confidence", "ess_modes"} <= set(parsed.quantities)
    assert parsed.quantities.count("suspect_thumbnail") == len(report["suspect_frames"]) >= 1
    text = " ".join(parsed.text)
    for needle in (report["config_hash"], report["method"], report["pfseg_version"], str(report["seed"])):
        assert needle in text


def test_run_page_holds_the_smoothing_and_the_spectrum(tmp_path, capsys):
    frames, _ = moving_disk_sequence(n_frames=8, shape=(48, 56), noise=0.05)
    write_png_folder(tmp_path / "in", frames)
    argv = ["run", tmp_path / "in", "--init", "circle:16,15,7", "-o", tmp_path / "r", "-q"]
    code, _, err = run([*argv, "--set", "tracker.n_particles=8", "--set", "smoother.trajectories=10"], capsys)
    assert code == 0, err
    parsed = check_self_contained(tmp_path / "r" / "report.html")
    assert {"overview", "area", "confidence", "ess_modes", "dice_tracked_vs_smoothed", "psd", "k_over_time"} <= set(
        parsed.quantities
    )
    smooth = check_self_contained(tmp_path / "r" / "smooth" / "report.html")
    assert {"area", "confidence", "dice_tracked_vs_smoothed"} <= set(smooth.quantities)
    check_self_contained(tmp_path / "r" / "track" / "report.html")


def test_smooth_command_writes_its_page(tmp_path, capsys):
    _tracked(tmp_path, capsys, 5, "tracker.n_particles=8")
    code, _, err = run(["smooth", tmp_path / "t", "-o", tmp_path / "s", "--trajectories", "10", "-q"], capsys)
    assert code == 0, err
    parsed = check_self_contained(tmp_path / "s" / "report.html")
    assert "dice_tracked_vs_smoothed" in parsed.quantities
    assert json.loads((tmp_path / "s" / "report.json").read_text())["outputs"]["report_html"] == "report.html"


def test_many_suspect_frames_show_a_bounded_number_of_thumbnails():
    n = MAX_THUMBNAILS + 5
    frames = np.zeros((n, 20, 20))
    masks = np.zeros((n, 20, 20), bool)
    masks[:, 5:12, 5:12] = True
    rows = [
        {"index": t, "area_px": 49, "confidence": 0.2, "suspect": True, "suspect_reasons": ["fit"]} for t in range(n)
    ]
    report = {"stage": "track", "frames": rows, "suspect_frames": list(range(n)), "status": "complete"}
    parsed = Page(page(PageInputs(report, frames, masks), "many"))
    assert parsed.quantities.count("suspect_thumbnail") == MAX_THUMBNAILS
    assert "and 5 more" in " ".join(parsed.text)
    assert "ess_modes" not in parsed.quantities  # no ESS recorded: no empty plot


def test_batch_index_links_each_case_page(tmp_path):
    (tmp_path / "a#1").mkdir()  # a case id with a character that means something in a URL
    (tmp_path / "a#1" / "report.html").write_text("<html></html>")
    rows = [
        {"id": "a#1", "output": "a#1", "status": "ok", "frames": 4, "suspect_frames": [2], "seconds": 1.5},
        {"id": "b<x>", "output": "b", "status": "failed", "reason": "error: no such file", "frames": None},
    ]
    (tmp_path / "index.html").write_text(batch_page(tmp_path, rows))
    parsed = check_self_contained(tmp_path / "index.html")
    links = [a["href"] for t, a in parsed.tags if t == "a"]
    assert links == ["./a%231/report.html"]  # the failed case has no page to link
    assert "b<x>" in " ".join(parsed.text)  # escaped in the page, read back as text


@pytest.mark.skipif(shutil.which("chromium") is None, reason="headless Chromium (Debian's chromium) not installed")
def test_the_page_renders_in_headless_chromium(tmp_path, capsys):
    """Optional: the run page rendered by a real browser is a tall, non-blank picture."""
    out = _tracked(tmp_path, capsys, 6, "tracker.n_particles=8")
    shot = tmp_path / "shot.png"
    subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=1200,2400",
         f"--screenshot={shot}", (out / "report.html").as_uri()],
        capture_output=True, timeout=120, check=True,
    )  # fmt: skip
    picture = skio.imread(shot)
    assert picture.shape[0] == 2400 and picture.std() > 10  # drawn, not a blank page


def test_a_page_that_cannot_be_drawn_is_a_warning_not_a_lost_track(tmp_path, capsys, monkeypatch):
    import pfseg.io.html_report as html_report

    def broken(*args, **kwargs):
        raise ValueError("no figure today")

    monkeypatch.setattr(html_report, "page", broken)
    out = _tracked(tmp_path, capsys, 4, "tracker.method=single")
    report = json.loads((out / "report.json").read_text())
    assert report["outputs"]["report_html"] is None and not (out / "report.html").exists()
    assert any("report.html not written: ValueError: no figure today" in w for w in report["warnings"])


def test_single_contour_page_has_no_particle_plot(tmp_path, capsys):
    parsed = check_self_contained(_tracked(tmp_path, capsys, 4, "tracker.method=single") / "report.html")
    assert "area" in parsed.quantities and "ess_modes" not in parsed.quantities
