"""Parameter sweeps: ``welch-sim sweep SWEEP.toml``, many runs of one base scenario.

A sweep file names a base scenario and the scenario keys to vary, as a grid and/or as
random samples drawn with a seed. Example (``scenarios/sweeps/paper_kinematic_horizon.toml``)::

    name = "paper_kinematic_horizon"      # optional; default: the file's stem
    description = "..."                   # optional
    base = "paper_kinematic"              # shipped scenario name, or a TOML path
                                          # (relative paths: from the sweep file)
    seed = 0                              # seed of the random samples (integer >= 0)
    metric = "rms_position_error_m"       # optional; default metric of the plot

    [set]                                 # optional: fixed overrides of every run
    "run.duration" = 20.0

    [grid]                                # optional: every combination of these lists
    "controller.n_p" = [10, 30]

    [random]                              # optional: n samples of these distributions
    n = 4
    "initial.pose" = {low = [-0.1, -1.1, -0.2], high = [0.1, -0.9, 0.2]}
    "controller.q_weight" = {low = 1.0, high = 100.0, log = true}  # 3 weights, each drawn
    "controller.limb_model" = {choices = ["period_state", "semi_period"]}

Keys are ``TABLE.FIELD`` of a scenario (``run``, ``initial``, ``controller``, ``gait``,
``physics``, ``video``, validated like a scenario file) or ``reference.KEY`` /
``disturbance.KEY`` (merged into the base's table; a run's reference table is checked
for its type before any run starts, its disturbances when the run starts).
A key may appear in only one of ``[set]``, ``[grid]`` and ``[random]``.

Random distributions: ``{low, high}`` is uniform on [low, high] (an integer field draws
integers, both ends included; a tuple field such as ``initial.pose`` or
``controller.q_weight`` takes a scalar or a list per element and draws each element on
its own: for one value shared by the elements, list the choices or set the field);
``log = true`` makes it log-uniform (low > 0); ``{choices = [...]}`` picks one of the
values. Samples are drawn once, key by key in file order, from
``numpy.random.default_rng(seed)``; a scenario's own ``run.seed`` is not changed unless
swept or set.

Runs: the grid points (the first key varies slowest) times the random samples (each
grid point is combined with the same ``n`` samples), or the grid alone, or the samples
alone; with neither, the one run of the base with ``[set]``. Run ids are ``r0000``,
``r0001``, ... in that order.

Outputs in ``--out`` (default ``runs/sweeps/<name>/``): one directory per run with the
outputs of ``welch-sim run`` (written by :func:`welch_sim.app.run_scenario`; no video and
no plots unless ``--video`` / ``--plots``), ``plan.json`` (the parameters of every run),
``sweep.csv`` (one row per run: ``run_id``, the parameters, tuple values split into
``key[i]`` columns, the scalar metrics of ``summary.json``, ``status``, ``error``,
``resumed``) and ``sweep_<metric>.png`` (the metric against each swept parameter).

Status: ``ok``; ``unsafe`` (the run finished but the robot fell, detached or violated a
joint limit, as the exit code 3 of ``welch-sim run``); ``failed`` (it raised, e.g. an
invalid combination such as ``controller.n_c > controller.n_p``: the error's one line is
recorded and the sweep goes on; a run whose reference table its type does not take
(an unknown key, a bad value) or that its start would refuse for its cups,
``physics.odometry_fit = "vacuum"`` with ideal cups, is refused with the sweep file
before anything is written). A worker process that dies takes the runs it was
running with it (recorded as failed); the pool is restarted for the rest.
``interrupted``: the sweep was stopped (Ctrl-C) before this run finished.

Resume: running the same sweep into the same ``--out`` skips every run whose directory
holds a ``summary.json`` of a finished (not interrupted) run with the same parameters,
and re-reads its metrics. A ``--out`` made by a sweep with other parameters for some run
id is refused unless ``--force``, which re-runs those runs. A directory that is not a
sweep's output is refused unless ``--force``, and even then if it holds a file or
directory with a name the sweep writes (``plan.json``, ``sweep.csv``, ``sweep_*``, a run
id): the sweep never replaces what it did not write, and a run directory is replaced
only if it holds a run's outputs alone (:func:`welch_sim.outputs.check_output_dir`).

Backends: ``local`` is a process pool on this machine (spawn context: MuJoCo and OpenMP
do not survive a fork after initialisation; default: one worker per core). ``ray`` runs
the same tasks on a Ray cluster (``pip install -e '.[ray]'``; ``--address`` or
``RAY_ADDRESS``, else a local Ray instance with ``--workers`` CPUs). Ray workers write a
run into a local temporary directory and send its files back, so the nodes need
welch-sim installed but no shared file system; ``--workers`` caps the runs in flight.

Exit codes: 0 every run finished (ok or unsafe); 1 some runs failed (see ``sweep.csv``);
2 bad input (one line naming the file, the key and the allowed values); 130 interrupted
(the finished runs are kept and ``sweep.csv`` lists them; run again to resume). The
first Ctrl-C stops the workers (they ignore it themselves, see :func:`_worker_init`),
later ones wait until ``sweep.csv`` and the plot are written; a worker ends with the
sweep's process however that ends (``kill -9`` included). The
metric's name is checked against the first finished summary, so an unknown one is
reported (exit 2) after the runs, which are kept: run again with a valid one to plot.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from controllers.messages import did_you_mean, unknown_key
from welch_sim import scenario as scn
from welch_sim.exceptions import ParameterError, ScenarioError, WelchSimError, one_line
from welch_sim.interrupts import DEFER, NOTE, RAISE, Guard
from welch_sim.outputs import check_dir_name, check_not_dangling, check_output_dir
from welch_sim.scenario import Scenario, load_scenario, read_toml, with_overrides

DEFAULT_METRIC = "rms_position_error_m"
SWEEP_DIR = scn.SCENARIO_DIR / "sweeps"
_SWEEP_KEYS = ("name", "description", "base", "seed", "metric", "set", "grid", "random")
_FREE_TABLES = ("reference", "disturbance")
_STATUSES = ("ok", "unsafe", "failed", "interrupted")
_SWEEP_FILES = ("plan.json", "sweep.csv")  # and sweep_<metric>.png


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id and the overridden scenario keys."""

    run_id: str
    params: dict  # "table.field" -> value (tuples for tuple fields)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    name: str
    description: str
    source: str  # the sweep file
    base: Scenario
    seed: int
    metric: str
    fixed: dict  # "table.field" -> value, applied to every run
    swept: tuple[str, ...]  # keys of [grid] then [random], in file order
    runs: tuple[RunSpec, ...]


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` did: the rows of ``sweep.csv`` and where things went."""

    rows: list[dict]  # one per run, in run-id order
    out: Path
    csv_path: Path
    plot_path: Path | None
    n_resumed: int
    n_failed: int
    interrupted: bool = False


# ---- loading ---------------------------------------------------------------------------


def _err(src: str, key: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{src}: {key}: {msg}")


def _field(src: str, key: str):
    """The scenario dataclass field of ``key`` (None for reference.* / disturbance.*)."""
    table, _, name = key.partition(".")
    if table in _FREE_TABLES and name:
        return None
    fields = scn.table_fields(table) if name else None
    if fields is None:
        tables = [*scn._TABLES, "controller", "gait", *_FREE_TABLES]
        raise _err(
            src,
            key,
            f"unknown key{did_you_mean(table, tables)}; allowed: TABLE.FIELD with TABLE one "
            f"of {', '.join(tables)}",
        )
    if name not in fields:
        raise _err(src, key, unknown_key(name, fields))
    return fields[name]


def _value(src: str, key: str, value: Any, field) -> Any:
    """A value coerced and range-checked like the same key of a scenario file."""
    if field is None:
        return value
    if value is None and type(None) in getattr(field.type, "__args__", ()):
        return None
    v = scn._coerce(src, key, value, field)
    scn._check_value(src, key, v)
    return v


def _field_kind(field) -> tuple[str, int]:
    """("int" | "float" | "tuple" | "other", tuple length) of a dataclass field."""
    tp = field.type if not isinstance(field.type, str) else eval(field.type)  # noqa: S307
    args = [a for a in getattr(tp, "__args__", ()) if a is not type(None)]
    if getattr(tp, "__origin__", None) is tuple:
        return "tuple", len(tp.__args__)
    if args and len(args) == 1:
        tp = args[0]
    if getattr(tp, "__origin__", None) is tuple:
        return "tuple", len(tp.__args__)
    if tp is int:
        return "int", 1
    if tp is float:
        return "float", 1
    return "other", 1


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class _Distribution:
    """One ``[random]`` entry: uniform / log-uniform on [low, high], or a choice."""

    def __init__(self, src: str, key: str, spec: Any, field):
        self.key = key
        where = f"random.{key}"
        if not isinstance(spec, dict):
            raise _err(
                src, where, f"must be {{low = .., high = ..}} or {{choices = [..]}}, got {spec!r}"
            )
        extra = set(spec) - {"low", "high", "log", "choices"}
        if extra:
            k = sorted(extra)[0]
            raise _err(src, f"{where}.{k}", unknown_key(k, ("low", "high", "log", "choices")))
        self.choices = None
        if "choices" in spec:
            if set(spec) != {"choices"}:
                raise _err(src, where, "choices cannot be combined with low/high/log")
            ch = spec["choices"]
            if not isinstance(ch, list) or not ch:
                raise _err(src, where, f"choices must be a non-empty list, got {ch!r}")
            self.choices = [_value(src, key, v, field) for v in ch]
            return
        if "low" not in spec or "high" not in spec:
            raise _err(src, where, "needs both low and high (or choices)")
        if field is None:
            self.kind, n = "float", 1
        else:
            self.kind, n = _field_kind(field)
        if self.kind == "other":
            raise _err(src, where, "low/high apply to numbers only; use choices")
        self.log = spec.get("log", False)
        if not isinstance(self.log, bool):
            raise _err(src, where, f"log must be true or false, got {self.log!r}")

        def vec(name):
            v = spec[name]
            v = [v] * n if _is_number(v) else v
            if not isinstance(v, list) or len(v) != n or not all(_is_number(x) for x in v):
                shape = "a number" if n == 1 else f"a number or a list of {n} numbers"
                raise _err(src, f"{where}.{name}", f"must be {shape}, got {spec[name]!r}")
            if self.kind == "int" and not all(isinstance(x, int) for x in v):
                raise _err(src, f"{where}.{name}", f"must be an integer, got {spec[name]!r}")
            return np.asarray(v, dtype=float)

        self.low, self.high = vec("low"), vec("high")
        if np.any(self.low > self.high):
            raise _err(
                src, where, f"needs low <= high, got low = {spec['low']}, high = {spec['high']}"
            )
        if self.log and np.any(self.low <= 0):
            raise _err(src, where, f"log = true needs low > 0, got low = {spec['low']}")
        for end in (self.low, self.high):  # the ends must be valid values of the key
            _value(src, key, self._pack(end), field)

    def _pack(self, x: np.ndarray):
        if self.kind == "tuple":
            return [float(v) for v in x]
        if self.kind == "int":
            return int(round(float(x[0])))
        return float(x[0])

    def draw(self, rng: np.random.Generator):
        if self.choices is not None:
            return self.choices[int(rng.integers(len(self.choices)))]
        if self.kind == "int":
            lo, hi = self.low, self.high
            if self.log:
                x = np.floor(np.exp(rng.uniform(np.log(lo), np.log(hi + 1))))
                return int(min(x[0], hi[0]))
            return int(rng.integers(int(lo[0]), int(hi[0]) + 1))
        if self.log:
            x = np.exp(rng.uniform(np.log(self.low), np.log(self.high)))
        else:
            x = rng.uniform(self.low, self.high)
        x = np.clip(x, self.low, self.high)  # exp/log round-off at the ends
        return tuple(float(v) for v in x) if self.kind == "tuple" else float(x[0])


def _table(src: str, data: dict, name: str) -> dict:
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise _err(src, name, f"must be a table ([{name}]), got {t!r}")
    return t


def _load_base(src: str, base: Any, sweep_dir: Path) -> Scenario:
    if not isinstance(base, str) or not base:
        raise _err(src, "base", f"must be a shipped scenario name or a TOML path, got {base!r}")
    local = sweep_dir / base
    try:
        return load_scenario(str(local) if local.is_file() else base)
    except ScenarioError as exc:
        raise _err(src, "base", str(exc)) from None


def sweep_from_dict(data: dict, source: str = "<dict>", base_dir: Path | None = None) -> Sweep:
    """Validate a parsed sweep file into a :class:`Sweep` (see the module docstring)."""
    src = source
    for k in data:
        if k not in _SWEEP_KEYS:
            raise _err(src, k, unknown_key(k, _SWEEP_KEYS))
    if "base" not in data:
        raise _err(src, "base", 'is missing (e.g. base = "paper_kinematic")')
    base = _load_base(src, data["base"], base_dir or Path.cwd())
    name = data.get("name", Path(source).stem)
    why = check_dir_name(name)  # runs/sweeps/<name> stays inside runs/sweeps/
    if why:
        raise _err(src, "name", f"{why}, got {name!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(src, "description", f"must be a string, got {desc!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(src, "seed", f"must be an integer >= 0, got {seed!r}")
    metric = data.get("metric", DEFAULT_METRIC)
    if not isinstance(metric, str) or not metric:
        raise _err(src, "metric", f"must be the name of a summary.json key, got {metric!r}")

    seen: dict[str, str] = {}

    def claim(key: str, where: str) -> None:
        if key in seen:
            raise _err(src, f"{where}.{key}", f"is already given in [{seen[key]}]")
        seen[key] = where

    fixed = {}
    for key, v in _table(src, data, "set").items():
        claim(key, "set")
        fixed[key] = _value(src, key, v, _field(src, key))

    grid: dict[str, list] = {}
    for key, vals in _table(src, data, "grid").items():
        claim(key, "grid")
        field = _field(src, key)
        if not isinstance(vals, list) or not vals:
            raise _err(src, f"grid.{key}", f"must be a non-empty list of values, got {vals!r}")
        grid[key] = [_value(src, key, v, field) for v in vals]

    rnd = dict(_table(src, data, "random"))
    n = rnd.pop("n", None)
    dists = []
    if rnd or n is not None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _err(src, "random.n", f"must be an integer >= 1 (number of samples), got {n!r}")
        if not rnd:
            raise _err(src, "random", "has n but no key to sample")
        for key, spec in rnd.items():
            claim(key, "random")
            dists.append(_Distribution(src, key, spec, _field(src, key)))

    rng = np.random.default_rng(seed)
    samples = [{d.key: d.draw(rng) for d in dists} for _ in range(n or 0)] or [{}]
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    runs = []
    for point in points:
        for sample in samples:
            runs.append(RunSpec(f"r{len(runs):04d}", {**fixed, **point, **sample}))
    _check_runs(src, base, runs, seen)
    return Sweep(
        name=name,
        description=desc,
        source=str(source),
        base=base,
        seed=seed,
        metric=metric,
        fixed=fixed,
        swept=tuple(grid) + tuple(d.key for d in dists),
        runs=tuple(runs),
    )


def _check_runs(src: str, base: Scenario, runs: list, where: dict) -> None:
    """Refuse, before anything is written, an expanded run whose reference table its
    own start would refuse (an unknown key, a bad value), or that its start would refuse
    as bad input for the cups it runs with: ``physics.odometry_fit = "vacuum"``
    with ideal cups (:func:`welch_sim.runner.odometry_fit_problem`). The error names the
    sweep file, the run and its keys (with the table each is given in, ``where``). A run
    whose keys do not combine into a scenario (e.g. ``controller.n_c > controller.n_p``)
    is left to fail when it runs (module docstring, "Status")."""
    from controllers.exceptions import TrajectoryError
    from controllers.params import load_params
    from controllers.references import reference_from_config
    from welch_sim.model.params import model_params
    from welch_sim.runner import odometry_fit_problem, params_path

    def where_of(r):
        keys = ", ".join(
            f"{where[k]}.{k} = {json.dumps(_jsonable(v))}" for k, v in r.params.items()
        )
        return f"run {r.run_id} ({keys or 'the base alone'})"

    # The reference table is free-form in a sweep (its keys depend on its type): each
    # distinct one a run gives is built once here, so that an unknown key or a bad value
    # is refused with the sweep file before any run starts.
    built: set[str] = set()
    cups: dict = {}  # the model parameters of each params file, read once
    for r in runs:
        reference = any(k.startswith("reference.") for k in r.params)
        fit = r.params.get("physics.odometry_fit", base.physics.odometry_fit) == "vacuum"
        if not (reference or fit):
            continue
        try:
            s = apply_params(base, r.params)
        except ScenarioError:
            continue  # the run's own start reports it (module docstring, "Status")
        key = json.dumps(_jsonable(s.reference), sort_keys=True)
        if reference and key not in built:
            try:
                reference_from_config(s.reference, base_dir=s.base_dir, source="reference")
            except TrajectoryError as exc:
                raise _err(src, where_of(r), str(exc)) from None
            built.add(key)
        if fit:
            path = params_path(s)
            if path not in cups:
                try:
                    cups[path] = model_params(load_params(path))
                except (ScenarioError, ParameterError):  # the run's own start reports it
                    cups[path] = None
            why = None if cups[path] is None else odometry_fit_problem(s, cups[path])
            if why is not None:
                raise _err(src, where_of(r), why)


def shipped_sweeps() -> list[Path]:
    """The sweep files shipped in ``scenarios/sweeps``, sorted by name."""
    return sorted(SWEEP_DIR.glob("*.toml"))


def list_sweeps() -> None:
    """Print each shipped sweep's name and description (``welch-sim list --sweeps``)."""
    for path in shipped_sweeps():
        try:
            desc = load_sweep(path).description
        except WelchSimError as exc:
            desc = f"(invalid: {exc})"
        print(f"{path.stem:24s} {desc}")


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep TOML file (a path, or the name of one in ``scenarios/sweeps``)."""
    p = Path(path)
    if not p.is_file() and p.suffix != ".toml" and (SWEEP_DIR / f"{p}.toml").is_file():
        p = SWEEP_DIR / f"{p}.toml"
    if not p.is_file():
        shipped = [f.stem for f in shipped_sweeps()]
        raise ScenarioError(
            f"{p}: sweep file not found{did_you_mean(str(path), shipped)}; shipped sweeps "
            "(welch-sim list --sweeps): " + ", ".join(shipped)
        )
    return sweep_from_dict(read_toml(p), source=str(p), base_dir=p.parent)


def apply_params(base: Scenario, params: dict, source: str | None = None) -> Scenario:
    """``base`` with the ``"table.field"`` overrides applied (validated by ``with_overrides``;
    its errors name ``source``, by default the base's file with the sweep's keys)."""
    source = source or f"{base.source} with the run's sweep keys"
    changes: dict[str, dict] = {}
    for key, v in params.items():
        table, _, name = key.partition(".")
        if table in _FREE_TABLES and table not in changes:
            changes[table] = dict(getattr(base, table))
        changes.setdefault(table, {})[name] = v
    return with_overrides(base, source=source, **changes) if changes else base


# ---- running ---------------------------------------------------------------------------


def _jsonable(v):
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    return v


def _fingerprint(base: Scenario, params: dict) -> str:
    """Identifies what a run computes: the base scenario and its overrides."""
    text = repr(base) + json.dumps(_jsonable(params), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _row(status: str, summary: dict | None, error: str = "", seconds: float = 0.0) -> dict:
    return {"status": status, "summary": summary or {}, "error": error, "seconds": seconds}


def execute_run(base: Scenario, params: dict, out_dir: str, plots: bool, video: bool) -> dict:
    """Run one sweep point into ``out_dir``; never raises on a failed run.

    Returns ``{"status", "summary", "error", "seconds"}``. Module-level so that spawned
    pool workers and Ray workers can import it.
    """
    from welch_sim.app import run_scenario, unsafe_reasons
    from welch_sim.video import use_offscreen_gl

    use_offscreen_gl()  # a spawned worker has not imported mujoco yet

    t0 = time.perf_counter()
    try:
        s = apply_params(base, params)
        if not video and s.run.video:
            s = with_overrides(s, run={"video": False})
        if s.video.workers is None:  # the sweep runs a process per core already
            s = with_overrides(s, video={"workers": 0})
        summary, _ = run_scenario(s, Path(out_dir), plots=plots, force=False, quiet=True)
    except Exception as exc:  # noqa: BLE001 - a failed run is a result of the sweep
        return _row("failed", None, one_line(exc), time.perf_counter() - t0)
    if summary.get("interrupted"):
        return _row("failed", summary, "interrupted", time.perf_counter() - t0)
    status = "unsafe" if unsafe_reasons(summary) else "ok"
    return _row(status, summary, "; ".join(unsafe_reasons(summary)), time.perf_counter() - t0)


def execute_run_packed(base: Scenario, params: dict, plots: bool, video: bool):
    """:func:`execute_run` into a temporary directory; returns (row, {file name: bytes})."""
    with tempfile.TemporaryDirectory(prefix="welch-sweep-") as tmp:
        out = Path(tmp) / "run"
        row = execute_run(base, params, str(out), plots, video)
        files = {}
        if out.is_dir():
            files = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    return row, files


def _unpack(files: dict, out: Path) -> None:
    from welch_sim import outputs

    if not files:
        return
    od = outputs.open_output_dir(out)
    for name, data in files.items():
        if name != outputs.MARKER:  # the commit writes the marker
            (od.tmp / name).write_bytes(data)
    outputs.commit_output_dir(od)


def _worker_init() -> None:
    """Start of a local pool worker: ignore Ctrl-C and end with the sweep's process.

    A Ctrl-C at a terminal goes to every process of the foreground group; the sweep's
    own process handles it (it stops the workers and writes ``sweep.csv``), so a worker
    ignores it (started with SIGINT blocked, see :func:`welch_sim.interrupts.sigint_blocked`,
    so none can land before this runs). A worker must not outlive the sweep (``kill -9``
    of it, a crash): a thread waits on ``multiprocessing.parent_process().sentinel``,
    which becomes ready when the parent process ends (a pipe whose other end only the
    parent holds, on POSIX; the parent's process handle on Windows), and ends the worker.
    """
    import multiprocessing as mp
    import threading

    from welch_sim.interrupts import ignore_sigint_in_child

    ignore_sigint_in_child()
    parent = mp.parent_process()
    if parent is not None:
        threading.Thread(
            target=_exit_with_parent, args=(parent.sentinel,), name="parent-watch", daemon=True
        ).start()


def _exit_with_parent(sentinel) -> None:
    from multiprocessing.connection import wait

    wait([sentinel])
    os._exit(1)  # the parent is gone: nobody reads this run's result


def _local_backend(tasks, workers: int, on_done) -> None:
    """Run ``tasks`` [(run_id, base, params, out_dir, plots, video)] in a spawn pool."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from welch_sim.interrupts import sigint_blocked

    ctx = mp.get_context("spawn")

    def new_pool():
        return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)

    todo = list(reversed(tasks))
    pool = new_pool()
    running = {}
    try:
        while todo or running:
            while todo and len(running) < workers:
                task = todo.pop()
                with sigint_blocked():  # workers start with SIGINT blocked (then ignored)
                    running[pool.submit(execute_run, *task[1:])] = task
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                task = running.pop(fut)
                try:
                    on_done(task[0], fut.result())
                except BrokenProcessPool:
                    broken = True
                    on_done(
                        task[0], _row("failed", None, "worker process died (BrokenProcessPool)")
                    )
            if broken:  # the pool is unusable: the others in flight died with it
                for task in running.values():
                    on_done(
                        task[0], _row("failed", None, "worker process died (BrokenProcessPool)")
                    )
                running.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = new_pool()
    except BaseException:
        # Interrupted (or failed here): stop the workers now. Their list is taken before
        # shutdown, which drops it.
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for p in procs:
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=10.0)
        for task in running.values():  # what the stopped runs had begun to write
            shutil.rmtree(task[3], ignore_errors=True)
        raise
    pool.shutdown(wait=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ScenarioError(
            "--backend ray: ray is not installed; install the extra: pip install -e '.[ray]'"
        ) from None
    return ray


def _ray_backend(tasks, workers: int | None, on_done, address: str | None) -> None:
    """Run ``tasks`` as Ray tasks; files come back to this process and are written here."""
    ray = _import_ray()
    address = address or os.environ.get("RAY_ADDRESS") or None
    started = False
    if not ray.is_initialized():
        kw = {"address": address, "include_dashboard": False, "log_to_driver": False}
        if address is None:
            kw["num_cpus"] = workers or os.cpu_count() or 1
        ray.init(**kw)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_run_packed)
        cap = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        todo = list(reversed(tasks))
        running = {}
        while todo or running:
            while todo and len(running) < cap:
                task = todo.pop()
                running[remote.remote(task[1], task[2], task[4], task[5])] = task
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                task = running.pop(ref)
                try:
                    row, files = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a lost worker or node
                    row, files = _row("failed", None, one_line(exc)), {}
                _unpack(files, Path(task[3]))
                on_done(task[0], row)
    finally:
        if started:
            ray.shutdown()


def _read_summary(run_dir: Path) -> dict | None:
    """The summary of a completed run in ``run_dir`` (None if there is none)."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("interrupted"):
        return None
    return summary


def _prepare_out(sweep: Sweep, out: Path, force: bool) -> set[str]:
    """Check ``out`` can hold this sweep; returns the run ids its old plan agrees on."""
    plan = {r.run_id: _fingerprint(sweep.base, r.params) for r in sweep.runs}
    plan_path = out / "plan.json"
    old = None
    check_not_dangling(out)
    if out.exists():
        if not out.is_dir():
            raise ScenarioError(f"{out}: --out: exists and is not a directory")
        if plan_path.is_file():
            try:
                old = json.loads(plan_path.read_text()).get("fingerprints", {})
            except (OSError, ValueError, AttributeError):
                old = None
        names = sorted(p.name for p in out.iterdir())
        if old is None and names and not force:
            raise ScenarioError(
                f"{out}: --out: exists and is not a sweep's output; choose another "
                "directory or pass --force"
            )
        ids = {r.run_id for r in sweep.runs}
        taken = [n for n in names if n in _SWEEP_FILES or n.startswith("sweep_") or n in ids]
        if old is None and taken:
            raise ScenarioError(
                f"{out}: --out: holds {taken[0]}, which is not a sweep's and the sweep would "
                "replace it; choose another directory"
            )
        for run_id in ids & set(names):  # a run's directory is replaced only if it is one
            check_output_dir(out / run_id)
        changed = sorted(k for k, v in (old or {}).items() if plan.get(k) != v)
        if changed and not force:
            raise ScenarioError(
                f"{out}: --out: holds a sweep with other parameters for {len(changed)} runs "
                f"({changed[0]}, ...); choose another directory or pass --force to re-run them"
            )
    trusted = {k for k, v in (old or {}).items() if plan.get(k) == v}
    for r in sweep.runs:  # runs of another plan (or of none): never resumed
        if r.run_id not in trusted and (out / r.run_id).exists():
            shutil.rmtree(out / r.run_id, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "sweep": sweep.source,
        "name": sweep.name,
        "base": sweep.base.source,
        "seed": sweep.seed,
        "swept": list(sweep.swept),
        "runs": {r.run_id: _jsonable(r.params) for r in sweep.runs},
        "fingerprints": plan,
    }
    plan_path.write_text(json.dumps(doc, indent=2) + "\n")
    return trusted


def _param_columns(sweep: Sweep) -> list[tuple[str, str, int | None]]:
    """(column, key, element index) for every parameter, tuples split per element."""
    cols = []
    keys = list(dict.fromkeys([*sweep.fixed, *sweep.swept]))
    for key in keys:
        v = next((r.params[key] for r in sweep.runs if key in r.params), None)
        if isinstance(v, tuple | list) and all(_is_number(x) for x in v):
            cols += [(f"{key}[{i}]", key, i) for i in range(len(v))]
        else:
            cols.append((key, key, None))
    return cols


def _scalar(v) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, tuple | list | dict):
        return json.dumps(_jsonable(v))
    return str(v)


def write_table(sweep: Sweep, rows: list[dict], path: Path) -> list[str]:
    """Write ``sweep.csv``; returns its header."""
    pcols = _param_columns(sweep)
    metrics: list[str] = []
    for r in rows:
        for k, v in r["summary"].items():
            if _scalar(v) and k not in metrics:
                metrics.append(k)
    header = ["run_id", *[c for c, _, _ in pcols], *metrics, "status", "error", "resumed"]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            params = r["params"]
            pv = [
                _fmt(params.get(key) if i is None else params.get(key, [None] * (i + 1))[i])
                for _, key, i in pcols
            ]
            mv = [_fmt(r["summary"].get(m)) for m in metrics]
            w.writerow([r["run_id"], *pv, *mv, r["status"], r["error"], int(r["resumed"])])
    return header


def read_table(path: str | Path) -> list[dict]:
    """``sweep.csv`` (or the table of any sweep) as one dict per run, each cell typed
    back as :func:`write_table` wrote it: empty is None, ``True``/``False`` a bool, an
    integer an int, a number a float (written as its ``repr``, so read back exactly), a
    JSON list or table a list or dict, anything else the string. A string parameter
    that reads as a number (``"1"``) comes back as the number."""

    def cell(text: str):
        if text == "":
            return None
        if text in ("True", "False"):
            return text == "True"
        for kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        if text[0] in "[{":
            try:
                return json.loads(text)
            except ValueError:
                pass
        return text

    with open(path, newline="") as fh:
        return [{k: cell(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def plot_metric(sweep: Sweep, rows: list[dict], metric: str, path: Path) -> Path:
    """``metric`` against each swept parameter (one panel each), finished runs only."""
    from welch_sim.figures import agg_figure, save_png

    pcols = [c for c in _param_columns(sweep) if c[1] in sweep.swept]
    numeric = []
    for col, key, i in pcols:
        vals = [r["params"].get(key) for r in rows]
        vals = [v if i is None else v[i] for v in vals]
        if len({json.dumps(_jsonable(v)) for v in vals}) > 1:
            numeric.append((col, vals))
    panels = numeric or [("run", [r["run_id"] for r in rows])]
    fig = agg_figure(figsize=(4.2 * len(panels), 3.6))
    axes = fig.subplots(1, len(panels), squeeze=False)
    y = [r["summary"].get(metric) for r in rows]
    colors = {"ok": "C0", "unsafe": "C3"}
    for ax, (col, vals) in zip(axes[0], panels, strict=True):
        for status, color in colors.items():
            pts = [
                (x, v)
                for x, v, r in zip(vals, y, rows, strict=True)
                if r["status"] == status and _is_number(v)
            ]
            if pts and not all(_is_number(x) for x, _ in pts):
                pts = [(str(x), v) for x, v in pts]
            if pts:
                ax.plot(*zip(*pts, strict=True), "o", color=color, label=status, alpha=0.8)
        ax.set_xlabel(col)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    n_failed = sum(r["status"] == "failed" for r in rows)
    axes[0][0].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{sweep.name}: {metric}" + (f" ({n_failed} failed runs not shown)" if n_failed else "")
    )
    return save_png(fig, path)


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    metric: str | None = None,
    plots: bool = False,
    video: bool = False,
    force: bool = False,
    progress=None,
    summary_only: bool = False,
) -> SweepResult:
    """Run every run of ``sweep`` (resuming finished ones) and write the table and plot.

    ``progress(row, n_done, n_total)`` is called as each run finishes or is resumed.
    With ``summary_only`` each run's directory keeps its ``summary.json`` and
    ``periods.csv`` (and the plots or video asked for), not its per-tick tables
    (:data:`PER_TICK_FILES`). Returns a :class:`SweepResult` (its rows in run-id order).
    """
    if backend not in ("local", "ray"):
        raise ScenarioError(f"--backend: must be one of local, ray, got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ScenarioError(f"--workers: must be an integer >= 1, got {workers!r}")
    if backend == "ray":
        _import_ray()  # before any work: a clear message when the extra is missing
    out = Path(out)
    check_not_dangling(out)
    if not out.exists():  # made (empty) first, so that the lock covers the plan's writing
        out.mkdir(parents=True)
    lock = _lock_out(out) if out.is_dir() else None
    try:
        trusted = _prepare_out(sweep, out, force)
        drop = PER_TICK_FILES if summary_only else ()
        return _run_locked(
            sweep, out, trusted, workers, backend, address, metric, plots, video, progress, drop
        )
    finally:
        if lock is not None:
            os.close(lock)


#: A run's per-tick tables, which ``--summary-only`` does not keep (timeseries.csv is
#: about 68 kB per simulated second).
PER_TICK_FILES = ("timeseries.csv", "loads.csv")


def _lock_out(out: Path) -> int | None:
    """An exclusive lock on the directory ``out`` for this sweep (a descriptor to close;
    None where the platform has no ``flock``): two sweeps writing into one directory
    would overwrite each other's runs and table. The lock goes with the process."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        return None
    fd = os.open(out, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise ScenarioError(
            f"{out}: --out: another sweep is writing into it; wait for it to end or choose "
            "another directory"
        ) from None
    return fd


def _run_locked(
    sweep, out, trusted, workers, backend, address, metric, plots, video, progress, drop
):
    """:func:`run_sweep` once ``out`` is prepared and locked (``drop``: the files a
    finished run's directory does not keep)."""
    rows = {
        r.run_id: {"run_id": r.run_id, "params": r.params, "resumed": False, **_row("failed", None)}
        for r in sweep.runs
    }
    done_ids: set[str] = set()
    total = len(sweep.runs)

    def on_done(run_id: str, row: dict) -> None:
        for name in drop:
            (out / run_id / name).unlink(missing_ok=True)
        rows[run_id].update(row)
        done_ids.add(run_id)
        if progress is not None:
            progress(rows[run_id], len(done_ids), total)

    tasks = []
    from welch_sim.app import unsafe_reasons

    for r in sweep.runs:
        summary = _read_summary(out / r.run_id) if r.run_id in trusted else None
        if summary is not None:
            rows[r.run_id]["resumed"] = True
            why = unsafe_reasons(summary)
            on_done(r.run_id, _row("unsafe" if why else "ok", summary, "; ".join(why)))
            continue
        if (out / r.run_id).exists():  # an interrupted or foreign directory: run again
            shutil.rmtree(out / r.run_id, ignore_errors=True)
        tasks.append((r.run_id, sweep.base, r.params, str(out / r.run_id), plots, video))

    n_workers = workers or os.cpu_count() or 1
    interrupted = False
    # Ctrl-C while the runs go stops them; any further one waits until sweep.csv and
    # the plot of the finished runs are written (welch_sim.interrupts).
    with Guard(RAISE) as guard:
        try:
            if tasks and backend == "local":
                _local_backend(tasks, min(n_workers, len(tasks)), on_done)
            elif tasks:
                _ray_backend(tasks, workers, on_done, address)
        except KeyboardInterrupt:
            interrupted = True
        guard.set(DEFER, NOTE)
        return _finish(sweep, out, rows, done_ids, metric, interrupted or guard.requested)


def _finish(sweep: Sweep, out: Path, rows: dict, done_ids: set, metric, interrupted: bool):
    """Write ``sweep.csv`` and the plot of the finished runs; the :class:`SweepResult`."""
    ordered = [rows[r.run_id] for r in sweep.runs]
    for r in ordered:
        if r["run_id"] not in done_ids:
            r.update(status="interrupted", error="not run or not finished (sweep interrupted)")
    csv_path = out / "sweep.csv"
    write_table(sweep, ordered, csv_path)
    where = f"--metric {metric}" if metric else f"{sweep.source}: metric"
    metric = metric or sweep.metric
    plot_path = None
    finished = [r for r in ordered if r["status"] in ("ok", "unsafe")]
    if finished:
        # a metric is known if some finished run has it as a number; a summary key that
        # is null in every finished run (time_to_reach_s of runs that never reach) is
        # named as such, not as unknown
        allowed = list(
            dict.fromkeys(k for r in finished for k, v in r["summary"].items() if _is_number(v))
        )
        if metric not in allowed:
            if any(metric in r["summary"] for r in finished):
                raise ScenarioError(
                    f"{where}: metric {metric!r} is null in every finished run "
                    f"({len(finished)}), nothing to plot; numeric ones: " + ", ".join(allowed)
                )
            raise ScenarioError(
                f"{where}: unknown metric {metric!r}"
                f"{did_you_mean(metric, allowed)}; allowed: " + ", ".join(allowed)
            )
        plot_path = plot_metric(sweep, ordered, metric, out / f"sweep_{metric}.png")
    return SweepResult(
        rows=ordered,
        out=out,
        csv_path=csv_path,
        plot_path=plot_path,
        n_resumed=sum(r["resumed"] for r in ordered),
        n_failed=sum(r["status"] == "failed" for r in ordered),
        interrupted=interrupted,
    )


# ---- command line ----------------------------------------------------------------------


def add_sweep_parser(sub) -> None:
    """Register ``welch-sim sweep``."""
    p = sub.add_parser(
        "sweep",
        help="run a grid and/or random samples of scenario keys, in parallel",
        description="Run a sweep file (see scenarios/sweeps/): a base scenario, a [grid] "
        "and/or [random] samples over scenario keys such as controller.n_p or "
        "initial.pose. Writes one run directory per run, sweep.csv and a plot of --metric "
        "into --out; finished runs found there are skipped (resume). Exit codes: 0 every "
        "run finished, 1 some runs failed (listed in sweep.csv), 2 bad input, 130 "
        "interrupted.",
    )
    p.add_argument("sweep", help="sweep TOML file, or the name of one in scenarios/sweeps/")
    p.add_argument(
        "--workers",
        type=int,
        help="parallel runs (local default: the number of cores; ray: the runs in flight, "
        "default the cluster's CPUs)",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local: a process pool here; ray: a Ray cluster (pip install -e '.[ray]')",
    )
    p.add_argument(
        "--address",
        help="Ray cluster address for --backend ray (default: RAY_ADDRESS, else a local "
        "Ray instance)",
    )
    p.add_argument("--out", type=Path, help="output directory (default runs/sweeps/<name>/)")
    p.add_argument(
        "--metric",
        help=f"summary.json key plotted against the swept parameters (default: the file's "
        f"metric, else {DEFAULT_METRIC})",
    )
    p.add_argument("--plots", action="store_true", help="write each run's PNG plots (slower)")
    p.add_argument("--video", action="store_true", help="keep video.mp4 for physics runs")
    p.add_argument(
        "--summary-only",
        action="store_true",
        help="keep each run's summary.json and periods.csv, not its timeseries.csv and "
        "loads.csv (about 68 kB per simulated second each run)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="use an --out that is not this sweep's output; re-run runs whose parameters changed",
    )
    p.add_argument("--quiet", action="store_true", help="no line per finished run")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    if args.address is not None and args.backend != "ray":
        raise ScenarioError(
            f"--address: needs --backend ray (a Ray cluster's address), got --backend "
            f"{args.backend}"
        )
    sweep = load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be an integer >= 1, got {args.workers}")
    out = args.out if args.out is not None else Path("runs") / "sweeps" / sweep.name
    metric = args.metric or sweep.metric
    t0 = time.perf_counter()

    def progress(row, n_done, n_total):
        if args.quiet:
            return
        val = row["summary"].get(metric)
        what = f"{metric} = {val:.4g}" if _is_number(val) else row["error"]
        how = "resumed" if row["resumed"] else f"{row['seconds']:.1f} s"
        print(f"[{n_done}/{n_total}] {row['run_id']} {row['status']} ({how}) {what}", flush=True)

    res = run_sweep(
        sweep,
        out,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        metric=metric,
        plots=args.plots,
        video=args.video,
        summary_only=args.summary_only,
        force=args.force,
        progress=progress,
    )
    n = len(res.rows)
    n_stopped = sum(r["status"] == "interrupted" for r in res.rows)
    if not args.quiet:
        print(
            f"{sweep.name}: {n} runs ({res.n_resumed} resumed, {res.n_failed} failed"
            + (f", {n_stopped} not finished" if n_stopped else "")
            + f") in "
            f"{time.perf_counter() - t0:.1f} s; table in {res.csv_path}"
            + (f", plot in {res.plot_path}" if res.plot_path else "")
        )
    if res.interrupted:
        print(f"welch-sim: {sweep.name}: interrupted; run again to resume", file=sys.stderr)
        return 130
    if res.n_failed:
        print(
            f"welch-sim: {sweep.name}: {res.n_failed} of {n} runs failed (see {res.csv_path})",
            file=sys.stderr,
        )
        return 1
    return 0
