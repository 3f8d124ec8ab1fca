"""MuJoCo Playground's control tasks as brax-style envs: ``--env playground:CheetahRun``.

The tasks that fit this trainer are Playground's DeepMind Control Suite ones
(``dm_control_suite.ALL_ENVS``: CheetahRun, HopperHop, WalkerWalk, ...): continuous actions,
one observation vector, a fixed 1000-step horizon, and models that ship in Playground's
wheel. Its locomotion and manipulation tasks are refused: they terminate on falls, take
commands, and most load MuJoCo Menagerie's models, which Playground downloads at run time.

``PlaygroundEnv`` turns Playground's ``MjxEnv`` (its ``State`` holds ``data``) into brax's
``Env`` (``pipeline_state``), on MJX's JAX implementation (``impl="jax"``: Playground's
default, MuJoCo Warp, is not this trainer's pipeline). Needs ``pip install -e ".[playground]"``.
"""

from __future__ import annotations

from brax.envs.base import Env, State

from cgail_jax import envs

# The built-in task whose recipes each fitting task trains with, where one is its kin;
# every other fitting task takes halfcheetah's (none of them terminates).
KIN = {"CheetahRun": "halfcheetah", "HopperHop": "hopper", "HopperStand": "hopper",
       "SwimmerSwimmer6": "swimmer", "WalkerRun": "walker2d", "WalkerStand": "walker2d",
       "WalkerWalk": "walker2d"}


def _registry():
  try:
    from mujoco_playground import registry
  except ImportError as e:
    raise envs.TaskError(f"playground tasks need MuJoCo Playground, which is not installed "
                         f"({e}): pip install -e \".[playground]\"") from None
  return registry


def fitting(registry) -> tuple[str, ...]:
  """The Playground tasks this trainer takes: the DM Control Suite ones."""
  return tuple(sorted(registry.dm_control_suite.ALL_ENVS))


def load(name: str, registry=None) -> "PlaygroundEnv":
  """Playground's task ``name`` as a ``PlaygroundEnv`` (``registry``: Playground's
  ``mujoco_playground.registry``, or an object like it); a one-line ``TaskError`` for a
  task that is not Playground's, or does not fit."""
  registry = registry or _registry()
  fits = fitting(registry)
  if name not in fits:
    known = name in getattr(registry, "ALL_ENVS", ())
    why = ("is not one this trainer fits (Playground's locomotion and manipulation tasks "
           "terminate, take commands or download models at run time)" if known
           else "is not a MuJoCo Playground task")
    raise envs.TaskError(f"playground:{name} {why}; those that fit: {', '.join(fits)}")
  config = registry.get_default_config(name)
  overrides = {"impl": "jax"} if "impl" in config else {}
  env = registry.load(name, config_overrides=overrides)
  return PlaygroundEnv(env, registry.mjx_env.State, name,
                       episode_length=int(config["episode_length"]),
                       action_repeat=int(config.get("action_repeat", 1)))


class PlaygroundEnv(Env):
  """A Playground ``MjxEnv`` behind brax's ``Env`` interface.

  ``reset`` and ``step`` carry Playground's ``info`` and ``metrics`` through brax's state
  (the training wrappers add their own keys beside them); ``action_repeat`` > 1 steps the
  task that many times per action, summing the reward.
  """

  def __init__(self, env, state_cls, name: str, episode_length: int, action_repeat: int = 1):
    self._env = env
    self._state_cls = state_cls  # Playground's State, to hand its own type back to it
    self.name = name
    self.episode_length = episode_length
    self.action_repeat = action_repeat
    self.terminates = False  # only a simulation gone NaN ends a Control Suite episode
    self.recipe_from = KIN.get(name, "halfcheetah")
    self.recipe_why = ("its kin among the built-in tasks" if name in KIN
                       else "the rule: it never terminates")
    # no episode ends early and each starts from a random pose, so envs that all start at
    # step 0 restart together and rollouts hold no start between the time limits
    # (results/playground_cheetahrun/README.md)
    self.staggered_starts = True
    size = env.observation_size
    self._observation_size = size  # Playground's: an eager eval_shape of reset

  @property
  def observation_size(self):
    return self._observation_size

  @property
  def action_size(self) -> int:
    return int(self._env.action_size)

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def dt(self) -> float:
    return float(self._env.dt) * self.action_repeat

  @property
  def mj_model(self):
    return self._env.mj_model

  def reset(self, rng) -> State:
    s = self._env.reset(rng)
    return State(pipeline_state=s.data, obs=s.obs, reward=s.reward, done=s.done,
                 metrics=dict(s.metrics), info=dict(s.info))

  def step(self, state: State, action) -> State:
    s = self._state_cls(state.pipeline_state, state.obs, state.reward, state.done,
                        state.metrics, state.info)
    reward = 0.0
    for _ in range(self.action_repeat):
      s = self._env.step(s, action)
      reward = reward + s.reward
    return state.replace(pipeline_state=s.data, obs=s.obs, reward=reward, done=s.done,
                         metrics=dict(s.metrics), info=dict(s.info))
