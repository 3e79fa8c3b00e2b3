"""The documentation names only what exists: module paths in README and docs/, and every
option of every command in docs/cli.md."""

from __future__ import annotations

import re
import sys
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


def _bench_results():
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_results", ROOT / "bench" / "results.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_every_measured_block_of_the_results_page_is_written_by_its_benchmark() -> None:
    """A block is the benchmark's stamp and its output, nothing typed: each one known to
    ``bench/results.py``, once, with the command it names, a commit and the output fenced."""
    results = _bench_results()
    text = results.PAGE.read_text(encoding="utf-8")
    names = results.blocks_in(text)
    assert names and len(names) == len(set(names))
    assert set(names) == set(results.BLOCKS)
    assert text.count("<!-- measured: ") == text.count("<!-- end measured -->") == len(names)
    for name in names:
        body = text.split(f"<!-- measured: {name} -->\n")[1].split("<!-- end measured -->")[0]
        command = " ".join(["python", *results.BLOCKS[name]])
        stamp = re.escape(f"`{command}` at commit `") + r"[0-9a-f]{7,}[^`]*`, .*load average"
        assert re.match(stamp, body), (name, body[:200])
        assert "\n```text\n" in body and body.endswith("```\n"), name


def test_a_measured_block_is_replaced_and_nothing_else() -> None:
    results = _bench_results()
    text = "a\n<!-- measured: x -->\nold\n<!-- end measured -->\nb 1.0\n<!-- measured: y -->\nkeep\n<!-- end measured -->\n"
    out = results.replace_block(text, "x", "new\n")
    assert out == text.replace("old\n", "new\n")
    assert results.blocks_in(out) == ["x", "y"]
