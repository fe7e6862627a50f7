"""The README stays true: its Python examples run and print what it shows, its commands exist, and CI runs
the test command it gives."""

from __future__ import annotations

import contextlib
import io
import itertools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _examples():
    """(python code, expected output) for every python block that a text block follows."""
    blocks = re.findall(r"```(\w+)\n(.*?)```", README, flags=re.S)
    out = []
    for (lang, code), (next_lang, text) in itertools.pairwise(blocks):
        if lang == "python" and next_lang == "text":
            out.append((code, text))
    return out


EXAMPLES = _examples()


def test_the_readme_has_examples():
    assert len(EXAMPLES) >= 4


@pytest.mark.parametrize("index", range(len(EXAMPLES)))
def test_readme_python_example_prints_what_the_readme_shows(index):
    code, expected = EXAMPLES[index]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, f"README example {index + 1}", "exec"), {"__name__": "readme"})
    assert printed.getvalue().strip() == expected.strip()


def test_every_command_the_readme_names_exists():
    from service.cli.main import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    named = set(re.findall(r"`continuum ([a-z][a-z-]+)", README)) | set(re.findall(r"\$ continuum ([a-z-]+)", README))
    assert named, "no commands found"
    assert named <= set(commands), named - set(commands)
    request = commands["request"]._subparsers._group_actions[0].choices
    assert set(re.findall(r"`continuum request ([a-z]+)", README)) <= set(request)


def test_ci_runs_the_test_command_the_readme_gives():
    command = "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/python -m pytest -q"
    assert command in README
    assert command in (ROOT / ".ci" / "run").read_text()
