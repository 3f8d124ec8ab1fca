"""Tasks that are not built in: MuJoCo Playground's (``playground:<Name>``, ``playground.py``)
and a user's own environment (``module:factory``).

A factory is any callable of no arguments, named ``module:attribute`` (an importable module,
the working directory on the path, or a ``.py`` file: ``path/to/my_env.py:make``), that
returns a brax-style env: ``reset(rng) -> State``, ``step(state, action) -> State``, int
``observation_size`` and ``action_size`` (brax's ``Env``, over MJX or pure JAX). The env may
say more in optional attributes, read once when the task is first named:

* ``episode_length`` (int, default 1000): the time limit;
* ``terminates`` (bool): True if an episode may end before the time limit, False if only
  the time limit ends one; absent, the task is taken to possibly terminate;
* ``recipe_from`` (a built-in task): whose recipes (``recipes.py``) it trains with; absent,
  hopper's for a task that may terminate, halfcheetah's for one that never does. The
  commands' ``--recipe-from T`` overrides it;
* ``staggered_starts`` (bool, default False): the adversarial learners start each training
  env's first episode at a random step of the time limit, so the envs do not all restart
  in the same iteration (``PPOConfig.staggered_starts``; run.py's ``--staggered-starts``
  overrides it).

The env is built once per process and shared by every ``envs.make`` of the task.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path

import jax.numpy as jnp
from brax.envs.base import State, Wrapper

from cgail_jax import envs

PLAYGROUND = "playground:"
SOURCES = ("valid tasks: {builtin} (built in), playground:<Name> (MuJoCo Playground's "
           "control tasks, pip install -e \".[playground]\") or module:factory (your own: a "
           "function returning a brax-style env, e.g. my_envs:make or path/to/my_env.py:make)")

_RESOLVED: dict[str, envs.TaskSpec] = {}
_ENVS: dict[str, object] = {}


def sources() -> str:
  """Where task names come from, for the line of a name that is none of them."""
  return SOURCES.format(builtin=", ".join(sorted(envs.TASKS)))


def resolve(name: str) -> envs.TaskSpec:
  """The spec of ``playground:<Name>`` or ``module:factory`` (built on first use)."""
  if name in _RESOLVED:
    return _RESOLVED[name]
  if name.startswith(PLAYGROUND):
    from cgail_jax.envs import playground
    env = playground.load(name[len(PLAYGROUND):])
  elif name.count(":") == 1 and all(part.strip() for part in name.split(":")):
    env = call_factory(name)
  else:
    raise envs.UnknownTaskError(f"unknown task {name!r}; {sources()}")
  spec = spec_of(name, env)
  _ENVS[name], _RESOLVED[name] = env, spec
  return spec


def call_factory(name: str):
  """The env ``module:factory`` returns; a ``TaskError`` naming what went wrong."""
  module_name, attribute = name.split(":")
  try:
    module = _import(module_name)
  except Exception as e:  # noqa: BLE001 -- the user's module may raise anything on import
    raise envs.TaskError(f"{name}: cannot import {module_name!r} ({_line(e)}); "
                         f"{sources()}") from None
  factory = getattr(module, attribute, None)
  if not callable(factory):
    raise envs.TaskError(f"{name}: {module_name} has no callable {attribute!r}")
  try:
    return factory()
  except Exception as e:  # noqa: BLE001 -- as above: reported in one line, with its type
    raise envs.TaskError(f"{name}: the factory raised {_line(e)}") from None


def _import(module_name: str):
  if module_name.endswith(".py"):
    path = Path(module_name)
    if not path.is_file():
      raise FileNotFoundError(f"no file {path}")
    spec = importlib.util.spec_from_file_location(f"cgail_user_env_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
  if os.getcwd() not in sys.path and "" not in sys.path:
    sys.path.insert(0, os.getcwd())  # as `python -m` would: the user's module beside them
  return importlib.import_module(module_name)


def _line(e: Exception) -> str:
  text = str(e).strip().splitlines()
  return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def spec_of(name: str, env) -> envs.TaskSpec:
  """What the trainer needs of ``env`` (see the module's docstring); a ``TaskError`` for an
  env that lacks something, or says something out of range."""
  missing = [m for m in ("reset", "step") if not callable(getattr(env, m, None))]
  if missing:
    raise envs.TaskError(f"{name}: the factory returned {type(env).__name__}, which has no "
                         f"{' or '.join(missing)}: a brax-style env is needed")
  sizes = {}
  for attr in ("observation_size", "action_size"):
    try:
      value = getattr(env, attr)
    except Exception as e:  # noqa: BLE001 -- brax's observation_size resets the env
      raise envs.TaskError(f"{name}: reading {attr} raised {_line(e)}") from None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
      raise envs.TaskError(f"{name}: {attr} must be an int >= 1, got {value!r} (a dict of "
                           "observations is not supported: flatten it into one vector)")
    sizes[attr] = value
  length = getattr(env, "episode_length", envs.EPISODE_LENGTH)
  if isinstance(length, bool) or not isinstance(length, int) or length < 1:
    raise envs.TaskError(f"{name}: episode_length must be an int >= 1, got {length!r}")
  terminates = getattr(env, "terminates", None)
  if terminates not in (None, True, False):
    raise envs.TaskError(f"{name}: terminates must be True or False, got {terminates!r}")
  may_terminate = terminates is not False  # unknown: it may
  recipe_from = getattr(env, "recipe_from", None)
  if recipe_from is None:
    recipe_from = "hopper" if may_terminate else "halfcheetah"
    why = ("the rule: it may terminate" if may_terminate
           else "the rule: it never terminates")
  elif recipe_from in envs.TASKS:
    why = "its recipe_from"
  else:
    raise envs.TaskError(f"{name}: recipe_from must be one of {', '.join(envs.TASKS)}, "
                         f"got {recipe_from!r}")
  why = getattr(env, "recipe_why", why)  # an adapter's own reason (playground.py's)
  staggered = getattr(env, "staggered_starts", False)
  if staggered not in (True, False):
    raise envs.TaskError(f"{name}: staggered_starts must be True or False, got {staggered!r}")
  return envs.TaskSpec(
      constructor=lambda: _ENVS[name], mjx=envs.mj_model(env) is not None,
      terminates=may_terminate, never_terminates=not may_terminate, episode_length=length,
      builtin=False, recipe_from=recipe_from, recipe_why=why,
      staggered_starts=bool(staggered), **sizes)


def make(spec: envs.TaskSpec, fixed_horizon: bool = False):
  """The task's env; ``fixed_horizon`` on one that may terminate: ``NoTermination`` of it.
  A brax MJX env's model goes on this process's own device, as a built-in task's does
  (``envs.on_local_device``: else process 1 of a multi-process run cannot jit it)."""
  env = spec.constructor()
  if hasattr(getattr(env, "sys", None), "mj_model"):
    env.sys = envs.on_local_device(env.sys)
  return NoTermination(env) if fixed_horizon and spec.terminates else env


class NoTermination(Wrapper):
  """Steps on after the task says an episode ended (its ``done`` is dropped, and kept as
  ``info["unhealthy"]``), so episodes run to the time limit: a fixed horizon for a task whose
  own code cannot switch off its termination (brax's built-in tasks take
  ``terminate_when_unhealthy=False`` instead, ``envs.HealthFlag``)."""

  def reset(self, rng) -> State:
    state = self.env.reset(rng)
    state.info[envs.UNHEALTHY] = jnp.zeros_like(state.done)
    return state

  def step(self, state: State, action) -> State:
    state = self.env.step(state, action)
    state.info[envs.UNHEALTHY] = state.done
    return state.replace(done=jnp.zeros_like(state.done))
