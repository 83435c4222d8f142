"""The repository documents itself: the configuration reference is current, no link points outside it."""

import re
from pathlib import Path

from pfseg.config_schema import schema_markdown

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


def test_every_markdown_file_named_in_the_code_and_docs_is_in_the_repository():
    # a reference to a page the repository does not hold points outside it: nobody who clones pfseg has it
    held = {p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*.md") if ".venv" not in p.parts}
    names = {h.rsplit("/", 1)[-1] for h in held}
    pages = [ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("pfseg/**/*.py"), *ROOT.glob("benchmarks/*.py")]
    for page in pages:
        for ref in re.findall(r"[\w./*-]*[\w*-]\.md\b", page.read_text(encoding="utf-8")):
            ref = ref.lstrip("./")
            if "*" in ref:  # a glob such as benchmarks/*.md
                assert list(ROOT.glob(ref)), f"{page.name} names {ref}, which matches nothing in the repository"
                continue
            assert ".." not in ref and (ref in held or ref in names), f"{page.name} names {ref}, not in the repository"


def test_the_pfmt_guide_example_runs_as_written(capsys):
    """docs/pfmt.md's example is code a user copies: it must run and print the last mean."""
    text = (ROOT / "docs" / "pfmt.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1
    namespace: dict = {}
    exec(compile(blocks[0], "docs/pfmt.md", "exec"), namespace)
    assert namespace["paths"].shape == (20, 50, 3) and len(capsys.readouterr().out.split()) >= 3


def test_the_generated_tables_of_the_benchmark_docs_are_their_commands_output():
    """A block of docs/benchmarks.md that a benchmark writes holds that benchmark's file exactly: not edited by hand."""
    from benchmarks.markdown import blocks

    found = blocks((ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8"))
    assert found, "docs/benchmarks.md has no generated block"
    for name, text in found.items():
        assert text == (ROOT / name).read_text(encoding="utf-8"), f"{name} and its block in docs/benchmarks.md differ"


def test_a_benchmark_writes_its_block_of_the_docs(tmp_path, monkeypatch):
    from benchmarks import markdown

    monkeypatch.setattr(markdown, "ROOT", tmp_path)
    start, end = markdown.markers("benchmarks/x.md")
    docs = tmp_path / "benchmarks.md"
    docs.write_text(f"# intro\n{start}\nold table\n{end}\nafter\n", encoding="utf-8")
    (tmp_path / "benchmarks").mkdir()
    monkeypatch.setattr(markdown, "DOCS", docs)
    markdown.emit("| new | table |", tmp_path / "benchmarks" / "x.md")
    assert docs.read_text(encoding="utf-8") == f"# intro\n{start}\n| new | table |\n{end}\nafter\n"
    assert not markdown.include(tmp_path / "elsewhere.md", docs)  # no block of its own: the docs are left alone


def _target_files() -> dict:
    """{make target: the benchmark files it writes (``--markdown`` / ``--json``)} from the Makefile."""
    targets, current = {}, None
    for line in (ROOT / "Makefile").read_text(encoding="utf-8").splitlines():
        head = re.match(r"^([a-z][\w-]*):", line)
        if head:
            current = head.group(1)
        for path in re.findall(r"--(?:markdown|json) (benchmarks/\S+)", line):
            targets.setdefault(current, []).append(ROOT / path)
    return targets


def test_every_readme_figure_is_in_what_the_command_beside_it_wrote():
    """A figure of the README (a number with a decimal point) must stand in a file the `make` target named in its
    table row or paragraph writes: copied from a command's output, and still what its last run wrote."""
    targets = _target_files()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    pieces = [line for line in text.splitlines() if line.startswith("|")] + [
        p for p in text.split("\n\n") if not p.lstrip().startswith("|")
    ]
    checked = 0
    for piece in pieces:
        named = re.findall(r"`make (bench[\w-]*)`", piece)
        if not named:
            continue
        written = "".join(f.read_text(encoding="utf-8") for t in named for f in targets.get(t, []) if f.is_file())
        for number in re.findall(r"(?<![\w.])\d+\.\d+(?![\d.])", piece):  # 0.38x, 28.5 s, 43.7 %
            assert re.search(rf"(?<![\d.]){re.escape(number)}", written), f"{number} ({named}) is in no file they write"
            checked += 1
    assert checked >= 15


def test_every_figure_of_the_benchmark_docs_is_in_a_file_a_benchmark_wrote():
    """docs/benchmarks.md's prose reads its tables: a figure outside the generated blocks (a number with a decimal
    point, not inside backticks: a setting or a command) must stand in one of the files the benchmarks write, so a
    rerun that moves a figure shows here instead of leaving the prose behind. Measurements kept only as the record
    of a decision live in docs/decisions.md, at the commit they were made."""
    from benchmarks.markdown import blocks, markers

    prose = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    for name, body in blocks(prose).items():
        start, end = markers(name)
        prose = prose.replace(f"{start}\n{body}{end}", "")
    prose = re.sub(r"`[^`]*`", "", prose)
    written = "".join(p.read_text(encoding="utf-8") for p in sorted((ROOT / "benchmarks").glob("*.md")))
    # a figure read off a table may be rounded: 1.157 in a table is 1.16 in the prose
    read = {f"{float(n):.{d}f}" for n in re.findall(r"\d+\.\d+", written) for d in range(1, len(n.split(".")[1]) + 1)}
    figures = re.findall(r"(?<![\w.])\d+\.\d+(?![\d.])", prose)
    missing = sorted(set(figures) - read)
    assert len(figures) >= 100 and not missing, f"figures of docs/benchmarks.md in no benchmark's file: {missing}"
