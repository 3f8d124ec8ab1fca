"""The tasks, looked up by name: the five MuJoCo tasks of the paper on MJX and the point-mass
probe (``TASKS``), MuJoCo Playground's control tasks (``playground:CheetahRun``) and a
user's own environment (``module:factory``); ``external.py`` resolves the last two.

``make(name)`` returns an unbatched brax ``Env`` on the MJX pipeline with this project's
solver settings (see ``solver.py``); ``wrap_for_training`` adds batching, the 1000-step time
limit and automatic reset. Termination (the agent fell) and truncation (the time limit) are
kept apart: ``state.done`` is either, ``state.info["truncation"]`` marks the time limit, and
``state.info["final_obs"]`` holds the observation reached before an automatic reset, which
the value target bootstraps from on truncation. Every env ``make`` returns ends an episode
at a step that is not finite (``nonfinite.py``), and marks it in ``state.info``.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Callable

import jax
from brax.envs import ant, half_cheetah, hopper, walker2d
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers import training as brax_training
from mujoco import mjx

from cgail_jax.envs import nonfinite
from cgail_jax.envs import solver as solver_lib
from cgail_jax.envs.probe import PointMass
from cgail_jax.envs.swimmer import MJXSwimmer

EPISODE_LENGTH = 1000


@dataclasses.dataclass(frozen=True)
class TaskSpec:
  """What the trainer needs to know of a task: its constructor, sizes, termination, episode
  length, and for a task not built in, the built-in task whose recipes it trains with.

  Solver settings are ``solver.py``'s for the built-in MJX tasks; any other task steps
  with the settings its own model gives. Its demos live at ``data/demos/<file_name>.npz``
  and its expert at ``data/experts/<file_name>`` (``file_name(task)``).
  """

  constructor: Callable[..., Env]
  observation_size: int
  action_size: int
  mjx: bool = True  # False: a pure-JAX task, with no solver settings and nothing to draw
  terminates: bool = False  # the episode may end before the time limit (the agent fell)
  never_terminates: bool = False  # nothing but the time limit ends an episode
  episode_length: int = EPISODE_LENGTH  # the time limit, in env steps
  builtin: bool = True  # one of TASKS
  recipe_from: str | None = None  # not built in: the task of recipes.py it trains with
  recipe_why: str = ""  # ... and why that one
  # the imitation recipe starts each env's first episode at a random step of the time
  # limit (PPOConfig.staggered_starts), so the envs do not all restart together
  staggered_starts: bool = False


TASKS: dict[str, TaskSpec] = {
    "ant": TaskSpec(ant.Ant, 27, 8, terminates=True),
    "halfcheetah": TaskSpec(half_cheetah.Halfcheetah, 17, 6, never_terminates=True),
    "hopper": TaskSpec(hopper.Hopper, 11, 3, terminates=True),
    "swimmer": TaskSpec(MJXSwimmer, 8, 2, never_terminates=True),
    "walker2d": TaskSpec(walker2d.Walker2d, 17, 6, terminates=True),
    # Not a paper task: a probe whose optimal policy is known, so every command runs end
    # to end on a CPU in seconds (see probe.py).
    "pointmass": TaskSpec(PointMass, 2, 2, mjx=False),
}
PAPER_TASKS = ("ant", "halfcheetah", "hopper", "swimmer", "walker2d")


class TaskError(ValueError):
  """A task a user named that cannot be used: its factory fails, returns something that is
  not an env, or needs a package that is not installed. One line, naming the task."""


class UnknownTaskError(TaskError):
  """A task name that is none of ``TASKS``, ``playground:<Name>`` or ``module:factory``."""


def task_spec(name: str) -> TaskSpec:
  """The spec of task ``name``: one of ``TASKS``, else resolved (once per process) by
  ``external.resolve``. Raises ``TaskError``; an unknown name lists where names come from."""
  if name in TASKS:
    return TASKS[name]
  from cgail_jax.envs import external  # imports the user's module or Playground on demand
  return external.resolve(name)


def file_name(task: str) -> str:
  """The name ``task``'s files go by (demos, experts, run directories): a built-in task's
  own, else the name with ":" as "__" and anything but letters, digits, ".", "-" and "_" as
  "_" ("playground:CheetahRun" -> "playground__CheetahRun"), never a built-in's."""
  if task in TASKS:
    return task
  return re.sub(r"[^A-Za-z0-9._-]", "_", task.replace(":", "__")).lstrip(".") or "_"


def recipe_origin(task: str, override: str | None = None) -> tuple[str, str]:
  """(the task of ``recipes.py`` whose recipes ``task`` trains with, why that one): its own
  if built in; else ``override`` (``--recipe-from``) if given, else its spec's. A
  ``TaskError`` for an override on a built-in task, or one that names no built-in task."""
  spec = task_spec(task)
  if override is None:
    return (task, "built in") if spec.builtin else (spec.recipe_from, spec.recipe_why)
  if spec.builtin:
    raise TaskError(f"--recipe-from {override}: {task} is built in and trains with its own "
                    "recipes")
  if override not in TASKS:
    raise TaskError(f"--recipe-from must be one of {', '.join(TASKS)}, got {override!r}")
  return override, "--recipe-from"


def recipe_task(task: str, override: str | None = None) -> str:
  """The task of ``recipes.py`` whose recipes ``task`` trains with (``recipe_origin``)."""
  return recipe_origin(task, override)[0]


def mj_model(env):
  """The ``mujoco.MjModel`` that draws ``env`` (its ``mj_model`` or ``sys.mj_model``), or
  None for an env that has none (a pure-JAX task)."""
  model = getattr(env, "mj_model", None)
  if model is None:
    model = getattr(getattr(env, "sys", None), "mj_model", None)
  return model


def make(name: str, settings: str | solver_lib.SolverSettings = "tuned",
         fixed_horizon: bool = False, guard: bool = True) -> Env:
  """An unbatched MJX env for task ``name``, behind ``nonfinite.NonFiniteGuard``.

  Args:
    name: a task (``task_spec``).
    settings: ``"tuned"`` (this project's measured choice, the default), ``"brax"`` (the
      solver settings brax ships), or explicit ``SolverSettings``.
    fixed_horizon: on a task that ``terminates``, keep stepping after the agent falls
      (brax's ``terminate_when_unhealthy=False``; the healthy bonus is then paid only while
      healthy), so every episode runs to the time limit (a task not built in: its
      termination is ignored, ``external.NoTermination``). The standard task is the default.
      A task not built in keeps its own solver settings whatever ``settings`` says.
    guard: end an episode at a step that is not finite (``nonfinite.py``), outside the
      fixed horizon so it ends one of those too; False: the env as it is (a benchmark's
      baseline).
  """
  env = _make(name, settings, fixed_horizon)
  return nonfinite.NonFiniteGuard(env) if guard else env


def _make(name: str, settings, fixed_horizon: bool) -> Env:
  spec = task_spec(name)
  if not spec.builtin:
    from cgail_jax.envs import external
    return external.make(spec, fixed_horizon)
  if not spec.mjx:
    return spec.constructor()
  fixed = fixed_horizon and spec.terminates
  if name == "swimmer":
    env = spec.constructor()
  elif fixed:
    env = spec.constructor(backend="mjx", terminate_when_unhealthy=False)
  else:
    env = spec.constructor(backend="mjx")
  chosen = solver_lib.resolve(name, settings)
  env.sys = solver_lib.apply(on_local_device(env.sys), chosen)
  return HealthFlag(env, HEALTHY_METRIC[name]) if fixed else env


def make_eval_and_train(name: str, fixed_horizon: bool, guard: bool = True):
  """(the standard task, which evaluation always uses; the task to train on): one env,
  unless ``fixed_horizon`` asks for a second on a task that ``terminates``; ``guard`` as
  ``make``'s."""
  standard = make(name, guard=guard)
  if fixed_horizon and task_spec(name).terminates:
    return standard, make(name, fixed_horizon=True, guard=guard)
  return standard, standard


def on_local_device(sys):
  """``sys`` with its MJX model arrays on this process's first device.

  ``mjx.put_model`` (which brax's ``mjcf.load`` calls) puts the model on ``jax.devices()[0]``,
  which in a multi-process run (``--distributed``) is process 0's device: every other process
  would close over arrays it cannot address, and its first ``jit`` fails (nor can it copy
  them: the CPU backend has no cross-host transfers). So a process other than 0 puts the
  model again, on its own device, and takes those arrays in place of the ones it cannot
  address; arrays the env replaced since (its own timestep, say) are its own already. Where
  every array is addressable (one process, or process 0) this returns ``sys`` as it is.
  """
  def foreign(x):
    return isinstance(x, jax.Array) and not x.is_fully_addressable

  if not any(foreign(x) for x in jax.tree_util.tree_leaves(sys)):
    return sys
  local = mjx.put_model(sys.mj_model, device=jax.local_devices()[0])
  fresh = sys.replace(**local.__dict__)
  return jax.tree_util.tree_map(lambda old, new: new if foreign(old) else old, sys, fresh)


UNHEALTHY = "unhealthy"  # info key: 1 where the standard task would have ended the episode


# brax's metric of the healthy bonus, per task that terminates
HEALTHY_METRIC = {"ant": "reward_survive", "hopper": "reward_healthy",
                  "walker2d": "reward_healthy"}


class HealthFlag(Wrapper):
  """A built-in task at the fixed horizon (brax's ``terminate_when_unhealthy=False``) with
  ``info["unhealthy"]``: 1.0 at a step where the standard task would have ended the episode
  (the agent fell), so training can tell standing from lying on the floor. brax pays the
  healthy bonus only while healthy there, so its metric (``HEALTHY_METRIC``) is the flag's
  complement, times the bonus."""

  def __init__(self, env: Env, metric: str):
    super().__init__(env)
    self.metric = metric

  def reset(self, rng) -> State:
    state = self.env.reset(rng)
    state.info[UNHEALTHY] = jax.numpy.zeros_like(state.reward)
    return state

  def step(self, state: State, action) -> State:
    state = self.env.step(state, action)
    state.info[UNHEALTHY] = 1.0 - state.metrics[self.metric] / self.env._healthy_reward
    # brax's done is the Python float 0.0 here: weakly typed, so a chunk's state would come
    # back typed unlike the one it took, and the chunk program compile a second time
    return state.replace(done=jax.numpy.zeros_like(state.reward))


class FinalObsWrapper(Wrapper):
  """Records the observation of each step before an automatic reset can replace it.

  Sits between the episode wrapper and brax's ``AutoResetWrapper``, which swaps in the
  first observation on ``done`` but leaves ``info`` alone.
  """

  def reset(self, rng) -> State:
    state = self.env.reset(rng)
    state.info["final_obs"] = state.obs
    return state

  def step(self, state: State, action) -> State:
    state = self.env.step(state, action)
    state.info["final_obs"] = state.obs
    return state


def wrap_for_training(env: Env, episode_length: int = EPISODE_LENGTH) -> Env:
  """Batches ``env`` over a leading axis, adds the time limit and automatic reset.

  ``reset`` then takes keys of shape [B, 2] and returns a batched ``State``; ``step``
  takes actions float32 [B, action_size]. After reset an env restarts from its own first
  initial state (brax's ``AutoResetWrapper`` convention: cheap, and B envs still start
  from B different states).
  """
  env = brax_training.VmapWrapper(env)
  env = brax_training.EpisodeWrapper(env, episode_length, action_repeat=1)
  env = FinalObsWrapper(env)
  return brax_training.AutoResetWrapper(env)


__all__ = [
    "EPISODE_LENGTH", "PAPER_TASKS", "TASKS", "TaskError", "TaskSpec", "UnknownTaskError",
    "file_name", "make", "mj_model", "recipe_origin", "recipe_task", "task_spec", "wrap_for_training",
    "FinalObsWrapper", "HealthFlag", "UNHEALTHY",
]
