"""Generate the WelCH model files from the parameter source.

``python -m welch_sim.model.build [--params FILE] [--out DIR]`` (``make models``) builds
every text in memory first (MJCF robot and scenes, URDF, OBJ meshes, README) and only
then writes them, so a bad parameter file writes nothing: it prints one line naming the
key and the rule to stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controllers.exceptions import ParameterError
from controllers.params import DEFAULT_PARAMS_PATH
from welch_sim.exceptions import ModelBuildError
from welch_sim.model.generate import MODEL_DIR, build_model_files, write_model_files
from welch_sim.model.params import load_model_params


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m welch_sim.model.build",
        description="Generate welch.xml, scene_floor.xml, scene_wall.xml, welch.urdf, the "
        "meshes in assets/ and README.md from the robot parameter file.",
    )
    parser.add_argument(
        "--params",
        type=Path,
        default=DEFAULT_PARAMS_PATH,
        help=f"parameter file (TOML) to build from (default: {DEFAULT_PARAMS_PATH})",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=MODEL_DIR,
        help=f"folder to write the model files into (default: {MODEL_DIR})",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (0 ok, 2 bad parameters)."""
    args = build_parser().parse_args(argv)
    try:
        files = build_model_files(load_model_params(args.params), args.out)
    except (ParameterError, ModelBuildError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    write_model_files(files)
    print(f"wrote {len(files)} files to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
