"""examples/corner_still.py writes its stills beside the runs' outputs unless asked to
regenerate the figures docs/surfaces.md shows."""

from __future__ import annotations

import importlib.util
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", REPO / "examples" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tracked(path: Path) -> bool:
    try:
        out = subprocess.run(
            ["git", "ls-files", "--error-unmatch", str(path)],
            cwd=REPO,
            capture_output=True,
        )
    except FileNotFoundError:
        pytest.skip("git is not installed")
    return out.returncode == 0


def _surfaces_images() -> set[Path]:
    """The images docs/surfaces.md shows, as files."""
    doc = REPO / "docs" / "surfaces.md"
    return {
        (doc.parent / m).resolve() for m in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", doc.read_text())
    }


@pytest.mark.parametrize("scenario", ["floor_to_wall", "wall_to_floor", "floor_to_wall_outside"])
def test_corner_still_writes_no_tracked_file_unless_asked(scenario, monkeypatch):
    still = _load("corner_still.py")
    monkeypatch.chdir(REPO)
    default = still.output_path(still.parse_args([scenario])).resolve()
    assert default.is_relative_to(REPO / "runs")  # ignored by git, like the runs
    assert not _tracked(default)
    given = still.output_path(still.parse_args([scenario, "30", "--out", "/tmp/x.png"]))
    assert given == Path("/tmp/x.png")
    tracked = still.output_path(still.parse_args([scenario, "--tracked"])).resolve()
    assert _tracked(tracked) and tracked in _surfaces_images()


def test_corner_still_takes_a_time_without_a_scenario():
    still = _load("corner_still.py")
    args = still.parse_args(["12.5"])
    assert (args.scenario, args.t) == ("floor_to_wall", 12.5)
