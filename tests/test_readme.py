"""The README's lists against what they list: the [run] keys, the examples/ folder, the
exit codes of ``run --help``."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from welch_sim.cli import build_parser
from welch_sim.scenario import RunConfig

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()


def test_the_run_table_lists_every_key_it_takes():
    listed = re.search(r"`\[run\]` \(([^)]*)\)", README).group(1)
    keys = {k.strip() for k in listed.replace("\n", " ").split(",")}
    assert keys == {f.name for f in dataclasses.fields(RunConfig)}


def test_the_layout_row_of_examples_names_every_example():
    row = next(line for line in README.splitlines() if line.startswith("| `examples/` |"))
    for path in sorted((REPO / "examples").glob("*.py")):
        assert f"`{path.name}`" in row, path.name


def test_run_help_gives_every_exit_code_the_readme_gives():
    """The exit codes of the README's paragraph on them (each a number after "Exit codes:"
    or a semicolon) are each in ``run --help``, and so is the fallback share's key that
    the paragraph names among the reasons for 3."""
    para = " ".join(README.split("Exit codes:", 1)[1].split("\n\n", 1)[0].split())
    codes = re.findall(r"(?:^|; )(\d+)\b", para.strip())
    assert {"0", "2", "3", "130", "141"} <= set(codes), codes
    sub = build_parser()._subparsers._group_actions[0].choices["run"]
    text = " ".join(sub.format_help().split())
    for code in codes:
        assert re.search(rf"\b{code}\b", text), code
    assert "run.max_fallback_share" in para and "run.max_fallback_share" in text
