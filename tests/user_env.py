"""A user's own tiny MJX task, named ``tests.user_env:make`` (and its variants) by the tests
of ``--env module:factory``: a mass on a slide joint, pushed by a motor towards x = 1.

Reward 1 - |x - 1| per step; the episode ends if the mass leaves |x| < 2. Its jit is a few
seconds on a CPU: one joint, no contacts, no gravity.
"""

import jax
import jax.numpy as jnp
from brax.envs.base import PipelineEnv, State
from brax.io import mjcf

XML = """
<mujoco>
  <option timestep="0.05" gravity="0 0 0"/>
  <worldbody>
    <light pos="0 0 3"/>
    <geom type="plane" size="3 1 0.1" rgba="0.8 0.8 0.8 1" contype="0" conaffinity="0"/>
    <body name="mass" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" damping="1"/>
      <geom type="sphere" size="0.1" mass="1" rgba="0.2 0.4 0.8 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" gear="5" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
"""


class SlideMass(PipelineEnv):
  episode_length = 50  # the time limit, read by the trainer

  def __init__(self):
    super().__init__(sys=mjcf.loads(XML), backend="mjx", n_frames=1)

  @property
  def observation_size(self) -> int:
    return 2  # brax's own would reset the env eagerly to find it

  def reset(self, rng) -> State:
    q = jax.random.uniform(rng, (1,), minval=-0.5, maxval=0.5)
    ps = self.pipeline_init(q, jnp.zeros(1))
    zero = jnp.zeros(())
    return State(ps, self._obs(ps), zero, zero, {})

  def step(self, state: State, action) -> State:
    ps = self.pipeline_step(state.pipeline_state, action)
    x = ps.q[0]
    done = (jnp.abs(x) > 2.0).astype(jnp.float32)
    return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=1.0 - jnp.abs(x - 1.0),
                         done=done)

  def _obs(self, ps):
    return jnp.concatenate([ps.q, ps.qd])


def make():
  """The task as the trainer takes it: termination left unsaid (so: it may terminate)."""
  return SlideMass()


def _saying(**attributes):
  """The task with optional attributes set, as a user's env would say them."""
  env = SlideMass()
  for name, value in attributes.items():
    setattr(env, name, value)
  return env


def make_never_terminating():
  return _saying(terminates=False)


def make_walker_like():
  return _saying(recipe_from="walker2d")


def make_staggered():
  return _saying(terminates=False, staggered_starts=True)


def make_staggered_maybe():
  return _saying(staggered_starts="yes")


def make_raising():
  raise RuntimeError("no licence for this simulator")


def make_not_an_env():
  return {"observation_size": 2}


def make_dict_observations():
  env = SlideMass()
  env.__class__ = type("DictObs", (SlideMass,), {"observation_size": {"state": (2,)}})
  return env
