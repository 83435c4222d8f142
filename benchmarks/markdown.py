"""How every benchmark hands its table on: printed, written to ``--markdown FILE`` and to its block of the docs."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "benchmarks.md"


def markers(name: str) -> tuple:
    """The lines that open and close the block of ``docs/benchmarks.md`` the benchmark file ``name`` writes."""
    return f"<!-- {name}: written by its benchmark command, not by hand -->", f"<!-- end of {name} -->"


def blocks(docs: str) -> dict:
    """{file name: the text between its markers} of every generated block in ``docs``."""
    start, end = (re.escape(m).replace("NAME", "(?P<name>[^:]+)") for m in markers("NAME"))
    found = re.finditer(f"^{start}\n(?P<text>.*?)^{end.replace('(?P<name>[^:]+)', '(?P=name)')}$", docs, re.M | re.S)
    return {m["name"]: m["text"] for m in found}


def include(markdown: Path, docs: Path | None = None) -> bool:
    """Put the text of ``markdown`` into its block of ``docs`` (default ``DOCS``), if it has one there."""
    docs = DOCS if docs is None else docs
    try:
        name = Path(markdown).resolve().relative_to(ROOT).as_posix()
    except ValueError:  # a file outside the repository has no block
        return False
    text = docs.read_text(encoding="utf-8")
    start, end = markers(name)
    if start not in text or end not in text:
        return False
    i, j = text.index(start) + len(start) + 1, text.index(end)
    docs.write_text(text[:i] + Path(markdown).read_text(encoding="utf-8") + text[j:], encoding="utf-8")
    return True


def emit(text: str, markdown: Path | None) -> None:
    """Print ``text``; with ``markdown``, also write it there (UTF-8, one trailing newline) and into its block
    of ``docs/benchmarks.md`` (:func:`include`)."""
    print(text)
    if markdown:
        Path(markdown).write_text(text.rstrip("\n") + "\n", encoding="utf-8")
        include(Path(markdown))


def split_parser(doc: str, splits, seeds: int = 20) -> argparse.ArgumentParser:
    """The options a benchmark over seeded splits shares: ``--split`` (held-out by default), ``--seeds``, ``--markdown``."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--split", choices=list(splits), default="heldout")
    p.add_argument("--seeds", type=int, default=seeds)
    p.add_argument("--markdown")
    return p
