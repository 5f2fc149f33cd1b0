"""Writing a run's outputs: ``timeseries.csv``, ``periods.csv``, ``summary.json``.

A run writes into a hidden temporary directory inside its output directory and moves
the files into place only when everything is written, so an output directory never
holds half-written files (:func:`commit_output_dir`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from welch_sim.exceptions import ScenarioError

JOINT_COLUMNS = [f"leg{j}_q{k}" for j in range(1, 7) for k in range(1, 5)]
CSV_HEADER = (
    [
        "t",
        "x",
        "y",
        "theta",
        "x_ref",
        "y_ref",
        "theta_ref",
        "S_l",
        "Psi",
        "S_z",
        "period",
        "mpc_iters",
        "mpc_status",
        "mpc_ms",
    ]
    + JOINT_COLUMNS
    + [c + "_cmd" for c in JOINT_COLUMNS]
    + [f"leg{j}_suction" for j in range(1, 7)]
)
MARKER = ".welch-sim-run"  # marks a previous run's outputs and lists its files
TMP_PREFIX = ".welch-sim-tmp-"  # the hidden directory a run writes into first
PLOT_FILES = ("trajectory.png", "errors.png", "joints.png", "strides.png", "feasible_region.png")
RUN_FILES = ("timeseries.csv", "periods.csv", "summary.json", *PLOT_FILES, "video.mp4")


def check_dir_name(value) -> str | None:
    """Why ``value`` cannot name a directory inside ``runs/`` (None if it can).

    A run's name is one path component: not empty, not ``.`` or ``..``, no ``/`` or
    ``\\`` and no control character, so ``runs/<name>`` stays inside ``runs/``.
    """
    if not isinstance(value, str) or not value:
        return "must be a non-empty string"
    if value in (".", "..") or any(c in value for c in "/\\") or not value.isprintable():
        return "must be one directory name (no '/', '\\', control characters, '.' or '..')"
    return None


@dataclasses.dataclass(frozen=True)
class OutputDir:
    """Where a run's files go: ``path`` is ``--out`` as a real directory (``.`` and a
    symlink resolved), ``tmp`` the hidden directory inside it that they are written into
    first, ``created`` the directories made for the run (deepest first)."""

    out: Path
    path: Path
    tmp: Path
    created: tuple[Path, ...]


def _previous_outputs(path: Path) -> set[str] | None:
    """The files of the previous run in ``path`` (None: no marker, not a run's output)."""
    marker = path / MARKER
    if not marker.is_file():
        return None
    lines = marker.read_text(errors="replace").splitlines()[1:]
    names = {n for n in lines if check_dir_name(n) is None}
    return names or set(RUN_FILES)  # a marker without a list (older versions)


def check_not_dangling(out: Path) -> None:
    """Refuse an ``--out`` that is a symlink to nothing (it would be replaced or fail)."""
    if out.is_symlink() and not out.exists():
        raise ScenarioError(
            f"{out}: --out: is a symlink to {os.readlink(out)}, which does not exist; "
            "create that directory or choose another --out"
        )


def check_output_dir(out: Path, force: bool = False) -> Path:
    """The real directory that ``--out`` names, if a run may write there.

    The rules (README, "Where outputs go, and Ctrl-C"): a new or empty directory is
    written into; a previous run's outputs (the marker file and the files it lists) are
    replaced; a symlink to a directory is followed and a dangling one refused; other files are never
    touched: beside a previous run's outputs they are kept with ``--force`` and refused
    without it, and a directory holding anything else is refused, ``--force`` or not.

    Raises:
        ScenarioError: one line naming ``out`` and what is wrong (exit code 2).
    """
    out = Path(out)
    where = f"{out}: --out"
    check_not_dangling(out)
    path = Path(os.path.realpath(out))
    if path.exists() and not path.is_dir():
        raise ScenarioError(f"{where}: exists and is not a directory")
    if not path.is_dir():
        return path
    previous = _previous_outputs(path)
    ours = {MARKER} | (previous or set())
    foreign = sorted(
        p.name for p in path.iterdir() if p.name not in ours and not p.name.startswith(TMP_PREFIX)
    )
    if not foreign:
        return path
    shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
    if previous is None:
        raise ScenarioError(
            f"{where}: holds files that are not a previous run's outputs ({shown}); "
            "choose an empty or new directory (--force replaces a previous run's outputs only)"
        )
    clash = [n for n in foreign if n in RUN_FILES]
    if clash:
        raise ScenarioError(
            f"{where}: holds {clash[0]}, which is not the previous run's and a run would "
            "overwrite it; move it or choose another directory"
        )
    if not force:
        raise ScenarioError(
            f"{where}: holds other files beside a previous run's outputs ({shown}); pass "
            "--force to replace the run's outputs and keep those files, or choose another "
            "directory"
        )
    return path


def open_output_dir(out: Path, force: bool = False) -> OutputDir:
    """Check ``out`` (:func:`check_output_dir`), create it if needed and the hidden
    temporary directory inside it. Call before the run: nothing is lost to a bad --out."""
    out = Path(out)
    path = check_output_dir(out, force=force)
    missing = []
    p = path
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    try:
        path.mkdir(parents=True, exist_ok=True)
        _remove_abandoned(path)
        tmp = Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{os.getpid()}-", dir=path))
    except OSError as exc:
        _remove_empty(missing)
        raise ScenarioError(f"{out}: --out: cannot write there ({exc.strerror or exc})") from None
    return OutputDir(out=out, path=path, tmp=tmp, created=tuple(missing))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _remove_abandoned(path: Path) -> None:
    """Delete hidden directories that runs killed while writing (``kill -9``, a power cut)
    left in ``path``: those whose name carries the id of a process that no longer exists.
    A live run's directory, and one whose name has no id, are left alone."""
    for p in path.glob(TMP_PREFIX + "*"):
        pid = p.name[len(TMP_PREFIX) :].split("-", 1)[0]
        if p.is_dir() and not p.is_symlink() and pid.isdigit() and not _pid_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def _remove_empty(dirs) -> None:
    for d in dirs:
        try:
            d.rmdir()
        except OSError:
            return


def discard_output_dir(od: OutputDir) -> None:
    """Remove what a failed run wrote: the temporary directory and the ones made for it."""
    shutil.rmtree(od.tmp, ignore_errors=True)
    _remove_empty(od.created)


def _write_marker(od: OutputDir, names) -> None:
    staged = od.tmp / MARKER
    staged.write_text("welch-sim run outputs\n" + "".join(f"{n}\n" for n in sorted(names)))
    os.replace(staged, od.path / MARKER)  # atomic: the marker always lists every file


def commit_output_dir(od: OutputDir) -> None:
    """Move the completed files into place, replacing the previous run's.

    Files are moved one by one (``os.replace``, atomic each, within one file system since
    the temporary directory is inside the target), so the target itself is never
    renamed: it may be the working directory, a symlink's target or a mount point. The
    marker lists the old and the new files while they are moved, so an interruption
    leaves a directory that the next run recognises as its own.
    """
    try:
        new = sorted(p.name for p in od.tmp.iterdir())
        old = _previous_outputs(od.path) or set()
        _write_marker(od, old | set(new))
        for name in new:
            os.replace(od.tmp / name, od.path / name)
        for name in sorted(old - set(new)):
            with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                (od.path / name).unlink()
        _write_marker(od, new)
        od.tmp.rmdir()
    except OSError as exc:  # the disk filled up, the directory was removed, ...
        raise ScenarioError(
            f"{od.out}: --out: cannot move the outputs into place ({exc.strerror or exc}); "
            f"what was written is in {od.tmp}"
        ) from None


def write_timeseries(result, path: Path) -> None:
    """One row per control step, columns :data:`CSV_HEADER`, written in chunks."""
    n = result.n
    num = np.column_stack(
        [
            result.t,
            result.pose,
            result.pose_ref,
            result.u,
        ]
    )
    with open(path, "w", newline="") as fh:
        fh.write(",".join(CSV_HEADER) + "\n")
        chunk = 2000
        for a in range(0, n, chunk):
            b = min(n, a + chunk)
            lines = []
            for k in range(a, b):
                head = ",".join(map(_position_text, num[k]))
                mid = (
                    f"{result.period[k]},{result.mpc_iters[k]},"
                    f"{result.mpc_status[k]},{result.mpc_ms[k]:.4f}"
                )
                q = ",".join(f"{v:.7g}" for v in result.q[k].ravel())
                qc = ",".join(f"{v:.7g}" for v in result.q_cmd[k].ravel())
                sc = ",".join(f"{v:.4g}" for v in result.suction[k])
                lines.append(f"{head},{mid},{q},{qc},{sc}\n")
            fh.writelines(lines)


def _position_text(v: float) -> str:
    """A time, pose or stride value to 1e-6 (m, rad, s) at any magnitude: 9 significant
    digits below 1000 (finer than 1e-6 there), one more per decade above (at most 17,
    a double's full precision)."""
    a = abs(v)
    if not a >= 1e3 or a == math.inf:  # NaN, inf and the usual magnitudes
        return f"{v:.9g}"
    return f"{v:.{min(17, math.floor(math.log10(a)) + 7)}g}"


def write_periods(result, path: Path) -> None:
    """One row per stride period: timing, key points, the reference strides used."""
    seg = result.segmentation
    pt = result.period_times
    n_used = int(result.period.max()) + 1 if result.n else 0
    with open(path, "w", newline="") as fh:
        fh.write("period,t_start,T_sp,x_key,y_key,theta_key,S_l_ref,Psi_ref,S_z_ref\n")
        for i in range(len(seg.periods)):
            rows = np.nonzero(result.period == i)[0] if i < n_used else []
            ur = result.u_ref[rows[0]] if len(rows) else np.full(3, np.nan)
            p = seg.poses[i + 1]
            fh.write(
                f"{i},{pt[i]:.6f},{pt[i + 1] - pt[i]:.6f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},"
                f"{ur[0]:.6f},{ur[1]:.6f},{ur[2]:.6f}\n"
            )


def write_summary(summary: dict, path: Path) -> None:
    def clean(v):
        if isinstance(v, float) and not np.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v

    path.write_text(json.dumps(clean(summary), indent=2, sort_keys=False) + "\n")
