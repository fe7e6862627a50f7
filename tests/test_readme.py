"""The README and the pages of docs/ stay true: their Python examples run and print what they show, the
commands they name exist, their relative links lead to files and headings that exist, and CI runs the test
command the README gives."""

from __future__ import annotations

import contextlib
import io
import itertools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: The README and every page of docs/, as paths relative to the repository's root.
PAGES = ["README.md", *sorted(str(path.relative_to(ROOT)) for path in (ROOT / "docs").glob("*.md"))]
TEXT = {page: (ROOT / page).read_text() for page in PAGES}
README = TEXT["README.md"]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", flags=re.S | re.M)


def _blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced code block, in order."""
    return FENCE.findall(text)


def _prose(text: str) -> str:
    """The text without its fenced code blocks."""
    return FENCE.sub("", text)


def _examples() -> list[tuple[str, int, str, str]]:
    """(page, number, python code, expected output) for every python block that a text block follows."""
    out = []
    for page in PAGES:
        number = 0
        for (lang, code), (next_lang, text) in itertools.pairwise(_blocks(TEXT[page])):
            if lang == "python" and next_lang == "text":
                number += 1
                out.append((page, number, code, text))
    return out


EXAMPLES = _examples()


def test_the_pages_have_examples():
    assert len(EXAMPLES) >= 6
    assert {page for page, *_ in EXAMPLES} >= {"docs/python-api.md", "docs/grasp.md", "docs/environment.md"}


@pytest.mark.parametrize("page", PAGES)
def test_every_python_block_of_a_page_is_an_example_the_tests_run(page):
    """A python block with no text block after it would never run: every one must show its output."""
    blocks = sum(lang == "python" for lang, _ in _blocks(TEXT[page]))
    executed = sum(example[0] == page for example in EXAMPLES)
    assert executed == blocks, f"{page}: {blocks - executed} python block(s) without a text block of output after"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("page", "number", "code", "expected"),
    EXAMPLES,
    ids=[f"{page}-example{number}" for page, number, *_ in EXAMPLES],
)
def test_python_example_prints_what_the_page_shows(page, number, code, expected):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, f"{page} example {number}", "exec"), {"__name__": "docs_example"})
    assert printed.getvalue().strip() == expected.strip()


def _commands_named(text: str) -> list[list[str]]:
    """The words after ``continuum`` of every command a page names: in inline code and in shell blocks."""
    named = [span.split() for span in re.findall(r"`continuum ([^`]+)`", _prose(text))]
    for lang, body in _blocks(text):
        if lang == "sh":
            named += [line.split() for line in re.findall(r"^\s*(?:\$ )?continuum (.+)$", body, flags=re.M)]
    return [words for words in named if words]


@pytest.mark.parametrize("page", PAGES)
def test_every_command_a_page_names_exists(page):
    from service.cli.main import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices
    missing = set()
    for words in _commands_named(TEXT[page]):
        match = re.match(r"[a-z][a-z-]+", words[0])
        if match is None:  # `continuum COMMAND --help`, `continuum --version`
            continue
        name = match.group()
        if name not in commands:
            missing.add(name)
            continue
        sub = commands[name]._subparsers
        if words[0] == name and sub is not None and len(words) > 1 and re.fullmatch(r"[a-z]+", words[1]):
            if words[1] not in sub._group_actions[0].choices:
                missing.add(f"{name} {words[1]}")
    assert not missing, f"{page} names commands the parser does not have: {sorted(missing)}"


def test_the_readme_and_the_command_line_pages_name_commands():
    assert len(_commands_named(README)) >= 10
    assert len(_commands_named(TEXT["docs/cli.md"])) >= 10


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: its text lowercased, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip())
    text = re.sub(r"[^\w\- ]", "", text.lower())
    return text.replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every heading anchor of a page; a repeated heading gets -1, -2, ... as on GitHub."""
    seen: dict[str, int] = {}
    out = set()
    for heading in re.findall(r"^#{1,6} (.+)$", _prose(text), flags=re.M):
        anchor = github_anchor(heading)
        count = seen.get(anchor, 0)
        seen[anchor] = count + 1
        out.add(anchor if count == 0 else f"{anchor}-{count}")
    return out


def test_github_anchor_matches_githubs_slugs():
    assert github_anchor("Start-up: `python bench/startup.py`") == "start-up-python-benchstartuppy"
    wrong = "Where the printed paper is wrong, and what we do"
    assert github_anchor(wrong) == "where-the-printed-paper-is-wrong-and-what-we-do"
    assert github_anchor("Operator modes (teleop)") == "operator-modes-teleop"
    assert anchors("# A\n## A\n```sh\n# not a heading\n```\n") == {"a", "a-1"}


def _links(text: str) -> list[str]:
    """The targets of every markdown link and image, and of every HTML img, outside code."""
    prose = re.sub(r"`[^`\n]*`", "", _prose(text))
    return re.findall(r"\]\(([^)\s]+)\)", prose) + re.findall(r"<img [^>]*src=\"([^\"]+)\"", prose)


@pytest.mark.parametrize("page", PAGES)
def test_every_relative_link_leads_to_a_file_and_heading_that_exist(page):
    broken = []
    links = [link for link in _links(TEXT[page]) if not re.match(r"[a-z][a-z+.-]*:", link)]  # not http:, mailto:
    for link in links:
        path, _, anchor = link.partition("#")
        target = (ROOT / page).parent / path if path else ROOT / page
        if not target.resolve().is_relative_to(ROOT) or not target.exists():
            broken.append(f"{link}: no file {path}")
        elif anchor and (target.suffix != ".md" or anchor not in anchors(target.read_text())):
            broken.append(f"{link}: no heading #{anchor} in {path or page}")
    assert not broken, f"{page}: {broken}"


def test_the_readme_links_every_page_of_the_docs():
    linked = {link.partition("#")[0] for link in _links(README)}
    assert "docs/index.md" in linked
    assert {page for page in PAGES if page.startswith("docs/")} <= linked
    index = {link.partition("#")[0] for link in _links(TEXT["docs/index.md"])}
    assert {page.removeprefix("docs/") for page in PAGES if page.startswith("docs/")} - {"index.md"} <= index


def test_ci_runs_the_test_command_the_readme_gives():
    command = (
        "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && "
        ".venv/bin/python -m pytest -q -n 2 -m 'not timing' && .venv/bin/python -m pytest -q -m timing"
    )
    assert command in README
    assert command in (ROOT / ".ci" / "run").read_text()
