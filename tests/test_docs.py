"""The repository documents itself: the configuration reference is current, no link points outside it."""

import re
from pathlib import Path

from pfseg.config import schema_markdown

ROOT = Path(__file__).resolve().parents[1]


def test_configuration_reference_is_generated_from_the_schema():
    # regenerate with `make docs` when a key, default or meaning changes
    assert (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8") == schema_markdown() + "\n"


def test_every_local_link_of_the_readme_and_docs_resolves():
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.name} links to {target}, which is not in the repository"


def test_nothing_points_outside_the_repository():
    pages = [ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("pfseg/**/*.py"), *ROOT.glob("benchmarks/*.py")]
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert "../shared" not in text and "design.md" not in text, page
