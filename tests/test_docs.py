"""The documentation points only at files that exist, and CI runs the README's test command verbatim."""

import pathlib
import re

import pytest

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]
# Repository paths quoted in prose or code: docs pages, committed results files, shipped configs.
QUOTED_PATH = re.compile(r"\b((?:docs|benchmarks/results|results|configs)/[\w./-]*\w)")
MARKDOWN_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def documents() -> list[pathlib.Path]:
    return sorted([REPOSITORY / "README.md", *(REPOSITORY / "docs").glob("*.md"), *(REPOSITORY / "jaxdc").rglob("*.py"),
                   *(REPOSITORY / "configs").glob("*.py")])


def missing_references(document: pathlib.Path, text: str) -> list[str]:
    """Quoted repository paths and relative Markdown links of `text` that name no existing file or folder."""
    missing = []
    for path in QUOTED_PATH.findall(text):
        if "<" not in path and "*" not in path and not (REPOSITORY / path).exists():
            missing.append(path)
    for link in MARKDOWN_LINK.findall(text):
        if "://" not in link and not (document.parent / link).exists():
            missing.append(link)
    return missing


def test_missing_references_finds_broken_paths_and_links():
    # Negative control: a wrong page name, a wrong results file and a broken relative link are all reported.
    text = "see docs/nowhere.md and benchmarks/results/none.md, or [this](missing.md) and [ok](conventions.md#pixels)"
    assert missing_references(REPOSITORY / "docs" / "index.md", text) == [
        "docs/nowhere.md", "benchmarks/results/none.md", "missing.md"]


@pytest.mark.parametrize("document", documents(), ids=lambda p: str(p.relative_to(REPOSITORY)))
def test_every_reference_names_an_existing_file(document):
    assert missing_references(document, document.read_text()) == []


def test_ci_runs_the_readme_test_command_verbatim():
    readme = (REPOSITORY / "README.md").read_text()
    command = next(line.strip() for line in readme.splitlines() if "pip install -q -e '.[test]'" in line)
    ci = (REPOSITORY / ".ci" / "run").read_text().splitlines()
    assert command in [line.strip() for line in ci]
