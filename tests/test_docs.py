"""The documentation names only what exists: module paths in README and docs/, and every
option of every command in docs/cli.md."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest

from mqr_discover.cli import cli

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MODULE_PATH = re.compile(r"\b((?:mqr_discover|reference_model|bench|tests|examples)/[\w/]*\w\.\w+)")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_file_a_page_names_exists(page: Path) -> None:
    missing = sorted({m for m in MODULE_PATH.findall(page.read_text()) if not (ROOT / m).exists()})
    assert not missing, f"{page.name} names files that do not exist: {missing}"


@pytest.mark.parametrize("name", sorted(cli.commands))
def test_docs_cli_shows_every_option_of_every_command(name: str) -> None:
    text = (ROOT / "docs" / "cli.md").read_text()
    assert f"mqr-discover {name}" in text, f"docs/cli.md has no section for {name}"
    command = cli.commands[name]
    flags = [
        opt
        for p in command.params
        if isinstance(p, click.Option) and not p.hidden
        for opt in p.opts
        if opt.startswith("--") and opt != "--help"
    ]
    missing = [f for f in flags if f not in text]
    assert not missing, f"docs/cli.md does not mention {name} {missing}"
