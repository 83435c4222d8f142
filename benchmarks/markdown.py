"""How every benchmark script hands its table on: printed, and written to ``--markdown FILE`` when given."""

from __future__ import annotations

from pathlib import Path


def emit(text: str, markdown: Path | None) -> None:
    """Print ``text``; with ``markdown``, also write it there (UTF-8, one trailing newline)."""
    print(text)
    if markdown:
        Path(markdown).write_text(text.rstrip("\n") + "\n", encoding="utf-8")
