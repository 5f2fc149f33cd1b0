"""Loading a user's controller: ``[controller] policy = "module:factory"``.

``module`` is a Python file beside the scenario (``my_policy`` finds
``<scenario dir>/my_policy.py``, then ``./my_policy.py``), a path to a ``.py`` file
(relative to the scenario's folder or the working directory, or absolute), or a module
on ``sys.path``. ``factory`` is called once per run
with ``[controller.options]`` as keyword arguments and returns the policy. A factory
that declares a parameter named ``controller_config`` also gets the scenario's
:class:`controllers.paper.PaperControllerConfig` there (its ``[controller]`` and
``[gait]`` tables applied), for a policy that runs the paper's controller in some of its
phases (``controllers/corner_climb.py``); ``[controller.options]`` cannot set it.
The policy:

* ``level = "stride"``: an object with ``act(observation) -> (S_l, Psi, S_z)``, or a
  plain callable doing that; the testbed's task periods, tripod gait, IK and suction
  schedule (:class:`controllers.paper.StrideGaitController`) turn the stride into
  joints, as they do for the paper's MPC.
* ``level = "joint"``: an object with ``act(observation) -> Action`` (or a mapping with
  ``q``, 24 joint targets [rad], and ``suction``, 6 values in [0, 1]), or a callable.

Either may have ``reset(observation, task)``, called before the first tick. The
observation is a :class:`controllers.interface.Observation`, a mapping with the keys of
the Gymnasium environments' observations (``pose``, ``reference``, ``key_point``,
``joints``, ``cups``, ...), so a policy trained there runs here unchanged.

What the runner does with a policy's failures: a policy that cannot be loaded, or whose
``reset`` or first ``act`` raises or returns the wrong shape or a non-finite value, is
bad input (:class:`PolicyError`, exit 2, nothing written); a later failure stops the run
with the rows so far and ``policy_error`` in the summary (exit 3).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Any

from controllers.interface import Action, Observation, Task, checked_action
from controllers.paper import PaperControllerConfig, StrideContext, StrideGaitController
from welch_sim.exceptions import WelchSimError, one_line

#: the factory parameter through which a policy gets the scenario's controller settings
CONFIG_PARAMETER = "controller_config"


class PolicyError(WelchSimError):
    """A plug-in policy could not be loaded or failed on its first call."""


def load_factory(spec: str, base_dir: Path | None = None):
    """The factory named by ``spec`` (``"module:factory"``); PolicyError if not found."""
    if ":" not in spec:
        raise PolicyError(f"policy {spec!r}: must be 'module:factory'")
    mod_name, _, attr = spec.rpartition(":")
    if not mod_name or not attr:
        raise PolicyError(f"policy {spec!r}: must be 'module:factory'")
    module = _import(spec, mod_name, Path(base_dir) if base_dir is not None else Path.cwd())
    factory = getattr(module, attr, None)
    if factory is None or not callable(factory):
        raise PolicyError(f"policy {spec!r}: module {mod_name!r} has no callable {attr!r}")
    return factory


def _import(spec: str, mod_name: str, base_dir: Path):
    candidates = []
    path = Path(mod_name)
    folders = [base_dir] if base_dir.resolve() == Path.cwd().resolve() else [base_dir, Path.cwd()]
    if path.suffix == ".py":
        candidates += [path] if path.is_absolute() else [f / path for f in folders]
    elif "/" not in mod_name and "." not in mod_name:
        candidates += [f / f"{mod_name}.py" for f in folders]
    for file in candidates:
        if file.is_file():
            name = f"welch_sim_plugin_{file.stem}_{abs(hash(str(file.resolve())))}"
            loader = importlib.util.spec_from_file_location(name, file)
            module = importlib.util.module_from_spec(loader)
            sys.modules[name] = module  # what dataclasses and pickling look a module up in
            try:
                loader.loader.exec_module(module)
            except Exception as exc:  # noqa: BLE001 - any error in a user's module is bad input
                sys.modules.pop(name, None)
                raise PolicyError(
                    f"policy {spec!r}: importing {file} failed: {one_line(exc)}"
                ) from None
            return module
    searched = _searched(base_dir, folders)
    if path.suffix == ".py":
        where = "" if path.is_absolute() else f"; looked in {searched}"
        raise PolicyError(f"policy {spec!r}: file {path} not found{where}")
    try:
        return importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if mod_name == missing or mod_name.startswith(missing + "."):  # the module itself
            files = f"no {mod_name}.py in {searched}, and " if candidates else ""
            raise PolicyError(
                f"policy {spec!r}: cannot import {mod_name!r}: {files}no module "
                f"{mod_name!r} on sys.path"
            ) from None
        raise PolicyError(
            f"policy {spec!r}: importing {mod_name!r} failed: {one_line(exc)}"
        ) from None
    except Exception as exc:  # noqa: BLE001 - any error in a user's module is bad input
        raise PolicyError(
            f"policy {spec!r}: importing {mod_name!r} failed: {one_line(exc)}"
        ) from None


def _searched(base_dir: Path, folders: list[Path]) -> str:
    """The folders a policy file was looked for in, for the message."""
    if len(folders) == 1:
        return f"{folders[0]} (the scenario's folder and the working directory)"
    return f"{base_dir} (the scenario's folder) and {folders[1]} (the working directory)"


def make_plugin(
    spec: str,
    level: str,
    options: dict,
    base_dir: Path | None,
    geom,
    controller_config: PaperControllerConfig,
):
    """The plug-in as a :class:`controllers.interface.Controller` of the testbed."""
    factory = load_factory(spec, base_dir)
    kwargs = dict(options)
    if CONFIG_PARAMETER in options:
        raise PolicyError(
            f"policy {spec!r}: [controller.options] {CONFIG_PARAMETER} is the testbed's "
            "(the scenario's [controller] and [gait] tables), not an option"
        )
    if _takes_config(factory):
        kwargs[CONFIG_PARAMETER] = controller_config
    try:
        policy = factory(**kwargs)
    except Exception as exc:  # noqa: BLE001
        raise PolicyError(f"policy {spec!r}: the factory raised {one_line(exc)}") from None
    if not (callable(policy) or callable(getattr(policy, "act", None))):
        raise PolicyError(
            f"policy {spec!r}: the factory returned {type(policy).__name__}, which has no "
            "act(observation) and is not callable"
        )
    if level == "stride":
        return StrideGaitController(
            geom, PluginStride(policy, spec), controller_config.gait, name=f"policy {spec!r}"
        )
    return PluginJoint(policy, spec)


def _takes_config(factory) -> bool:
    """Whether ``factory`` declares a parameter :data:`CONFIG_PARAMETER`."""
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a builtin or C callable without a signature
        return False
    p = params.get(CONFIG_PARAMETER)
    return p is not None and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)


def _call(policy, observation):
    act = getattr(policy, "act", None)
    return act(observation) if callable(act) else policy(observation)


class _Plugin:
    """A user's policy with the optional ``reset(observation, task)``."""

    def __init__(self, policy: Any, spec: str):
        self.policy = policy
        self.name = f"policy {spec!r}"

    def reset(self, observation: Observation, task: Task) -> None:
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(observation, task)


class PluginStride(_Plugin):
    """A user's stride policy as a :class:`controllers.paper.StridePolicy`."""

    def stride(self, observation: Observation, context: StrideContext):
        del context
        return _call(self.policy, observation), {}


class PluginJoint(_Plugin):
    """A user's joint-level policy as a :class:`controllers.interface.Controller`."""

    def act(self, observation: Observation) -> Action:
        return checked_action(_call(self.policy, observation), self.name)
