"""How every benchmark script hands its table on: printed, and written to ``--markdown FILE`` when given."""

from __future__ import annotations

import argparse
from pathlib import Path


def emit(text: str, markdown: Path | None) -> None:
    """Print ``text``; with ``markdown``, also write it there (UTF-8, one trailing newline)."""
    print(text)
    if markdown:
        Path(markdown).write_text(text.rstrip("\n") + "\n", encoding="utf-8")


def split_parser(doc: str, splits, seeds: int = 20) -> argparse.ArgumentParser:
    """The options a benchmark over seeded splits shares: ``--split`` (held-out by default), ``--seeds``, ``--markdown``."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--split", choices=list(splits), default="heldout")
    p.add_argument("--seeds", type=int, default=seeds)
    p.add_argument("--markdown")
    return p
