"""Offscreen pictures of episodes: a short episode's frames differ from frame to frame, an
episode is cut at its termination, a sweep's run is picked by its flags, and a missing GL
is one line and exit 2. A pendulum stands in for an MJX task: its JAX integrator steps the
episode and its MjModel draws it (an MJX task's compile takes ~30 s on this CPU)."""

import importlib
import json
import importlib.util
import sys
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from PIL import Image

from cgail_jax import render

ROOT = Path(__file__).resolve().parent.parent
PENDULUM = """<mujoco><option timestep="0.02"/>
<worldbody><light pos="0 0 3"/><geom type="plane" size="2 2 .1" rgba=".8 .8 .8 1"/>
<camera name="track" pos="0 -2 0.8" xyaxes="1 0 0 0 0 1"/>
<body pos="0 0 1"><joint name="hinge" type="hinge" axis="0 1 0"/>
<geom type="capsule" fromto="0 0 0 0.6 0 0" size="0.06" rgba="1 .3 .3 1"/></body>
</worldbody></mujoco>"""


class PipelineState(NamedTuple):
  qpos: jnp.ndarray  # [1] the hinge angle
  qvel: jnp.ndarray  # [1]


class EnvState(NamedTuple):
  pipeline_state: PipelineState
  obs: jnp.ndarray
  reward: jnp.ndarray
  done: jnp.ndarray


class Pendulum:
  """A torque-driven pendulum in JAX with brax's State fields; it terminates once the angle
  passes ``limit``, so an episode's length is known."""
  dt = 0.02

  def __init__(self, limit: float):
    self.limit = limit

  def reset(self, key):
    ps = PipelineState(jnp.zeros(1), jnp.zeros(1))
    return EnvState(ps, jnp.zeros(2), jnp.float32(0), jnp.float32(0))

  def step(self, state, action):
    qvel = state.pipeline_state.qvel + self.dt * action
    ps = PipelineState(state.pipeline_state.qpos + self.dt * qvel, qvel)
    done = (jnp.abs(ps.qpos[0]) > self.limit).astype(jnp.float32)
    return EnvState(ps, jnp.concatenate([ps.qpos, ps.qvel]), jnp.float32(1), done)


def push(obs, key):
  return jnp.full((obs.shape[0], 1), 20.0)  # a constant torque: the angle grows as t^2


@pytest.fixture(scope="module")
def backend():
  try:
    return render.check_gl()
  except render.RenderError as e:
    pytest.skip(f"no offscreen OpenGL here: {e}")


def test_rollout_is_cut_at_termination():
  # angle after n steps: 20 dt^2 n(n+1)/2 = 0.004 n(n+1); first above 0.5 at n = 11
  episode = render.rollout(Pendulum(limit=0.5), push, jax.random.PRNGKey(0), 40)
  n = np.arange(1, 41)
  first = int(n[0.004 * n * (n + 1) > 0.5][0])
  assert episode.length == first == 11
  assert episode.ret == pytest.approx(first)  # reward 1 per step, the last one included
  assert episode.qpos.shape == (first + 1, 1) and episode.qvel.shape == (first + 1, 1)
  np.testing.assert_allclose(episode.qpos[:, 0], 0.004 * np.arange(first + 1)
                             * np.arange(1, first + 2), rtol=1e-5)


def test_frames_of_a_short_episode_are_images_that_differ(backend):
  model = mujoco.MjModel.from_xml_string(PENDULUM)
  episode = render.rollout(Pendulum(limit=1.5), push, jax.random.PRNGKey(0), 30)
  frames = render.frames(model, episode, height=60, width=80, every=4, backend=backend)
  assert len(frames) == len(range(0, episode.length + 1, 4)) >= 4
  for f in frames:
    assert f.shape == (60, 80, 3) and f.dtype == np.uint8
    assert f.std() > 5  # a drawn scene, not a blank buffer
  for a, b in zip(frames, frames[1:]):
    assert (a != b).any(axis=-1).sum() > 50  # pixels the pendulum moved over (>= 156 seen)
  # the same state draws the same picture: the differences are the motion
  again = render.frames(model, episode._replace(qpos=episode.qpos[:1], qvel=episode.qvel[:1]),
                        height=60, width=80, backend=backend)
  np.testing.assert_array_equal(again[0], frames[0])


def test_panels_strip_gif_and_mp4(tmp_path):
  short = [np.full((40, 30, 3), v, np.uint8) for v in (50, 100)]
  long = [np.full((40, 30, 3), v, np.uint8) for v in (150, 200, 250)]
  video = render.panels([short, long], ["a", "b"])
  assert len(video) == 3 and video[0].shape == (40, 60, 3)
  # the short episode holds its last frame, darkened (between its label and its note)
  assert video[2][20, 25, 0] == int(100 * 0.55) and video[2][20, 55, 0] == 250
  gif = render.write_gif(tmp_path / "v.gif", video, fps=10)
  with Image.open(gif) as im:
    assert im.n_frames == 3 and im.size == (60, 40)
  strip = render.write_strip(tmp_path / "s.png", [short, long], ["a", "b"], count=2)
  with Image.open(strip) as im:
    assert im.size == (2 * 30 + 4, 2 * 40)  # a row per episode, two moments
    assert np.asarray(im)[20, 34 + 25, 0] == int(100 * 0.55)  # the last: short has ended
  with Image.open(render.write_strip(tmp_path / "s2.png", [short, long], ["a", "b"], count=2,
                                     span=len(short))) as im:
    assert np.asarray(im)[20, 34 + 25, 0] == 100  # the moments of short's own episode
  pytest.importorskip("imageio_ffmpeg")
  mp4 = render.write_mp4(tmp_path / "v.mp4", video, fps=10)
  assert mp4.stat().st_size > 0


def test_pick_run_by_its_flags():
  labels = ["k=0,seed=0", "k=0,seed=1", "k=10,seed=0", "k=10,seed=1"]
  assert render.pick_run(labels) == 0
  assert render.pick_run(labels, k=10, seed=1) == 3
  assert render.pick_run(["k=1,alpha=-2,seed=0", "k=1,alpha=0,seed=0"], alpha=0) == 1
  with pytest.raises(ValueError, match="more than one run with k=10"):
    render.pick_run(labels, k=10)
  with pytest.raises(ValueError, match="no run with seed=7.*k=0,seed=0"):
    render.pick_run(labels, seed=7)


def test_missing_gl_is_one_line_and_exit_2(monkeypatch, capsys):
  real = importlib.import_module

  def no_osmesa(name, *args):
    if name == "mujoco.osmesa":
      raise ImportError("Unable to load OpenGL library\nlibOSMesa.so: cannot open")
    return real(name, *args)

  monkeypatch.setattr(render.importlib, "import_module", no_osmesa)
  with pytest.raises(render.RenderError, match="apt-get install.*libosmesa6"):
    render.check_gl("osmesa")
  spec = importlib.util.spec_from_file_location("render_script",
                                                ROOT / "experiments" / "render.py")
  script = importlib.util.module_from_spec(spec)
  monkeypatch.setitem(sys.modules, "render_script", script)  # dataclasses look it up there
  spec.loader.exec_module(script)
  code = script.guarded(script.Config(expert=ROOT / "data" / "experts" / "hopper", gl="osmesa"))
  err = capsys.readouterr().err.strip().splitlines()
  assert code == 2 and len(err) == 1 and err[0].startswith("error: no OpenGL"), err


def test_run_policy_is_the_runs_own(tmp_path):
  # a pointmass sweep (the runner tests' configuration: their compiled programs are cached):
  # each run's restored policy, evaluated as the runner did last, gives its eval.json return
  from cgail_jax import envs, evaluation
  from cgail_jax.host import runner
  from cgail_jax.host.config import RunConfig
  path = runner.run(RunConfig(env="pointmass", algo="cgail", k="0,1", num_envs=16,
                              eval_episodes=4, chunks=2, total_steps=2 * 2 * 320,
                              out=tmp_path / "run"))
  results = json.loads((path / "eval.json").read_text())["runs"]
  env = envs.make("pointmass")
  for k, result in zip((0, 1), results):
    policy = render.run_policy(path, k=k)
    assert (policy.task, policy.label, policy.chunk, policy.env_steps) == (
        "pointmass", f"k={k},seed=0", 2, 2 * 2 * 320)
    returns = evaluation.evaluate(env, policy.policy_fn, jax.random.PRNGKey(10_000 + 1), 4)[0]
    assert float(returns.mean()) == pytest.approx(result["return_mean"], rel=1e-4)
  assert results[0]["return_mean"] != results[1]["return_mean"]  # two runs, two policies


def test_wide_floor_keeps_the_checker_squares():
  xml = """<mujoco><asset><texture name="t" builtin="checker" type="2d" width="8" height="8"/>
  <material name="m" texture="t" texrepeat="60 60"/></asset><worldbody>
  <geom type="plane" size="20 20 .1" material="m"/><geom type="sphere" size=".1"/>
  </worldbody></mujoco>"""
  model = mujoco.MjModel.from_xml_string(xml)
  wide = render.wide_floor(model, scale=50.0)
  np.testing.assert_allclose(wide.geom_size[0, :2], [1000, 1000])
  np.testing.assert_allclose(wide.geom_size[0, :2] / wide.mat_texrepeat[0],
                             model.geom_size[0, :2] / model.mat_texrepeat[0])
  np.testing.assert_allclose(wide.geom_size[1], model.geom_size[1])  # not a plane
  np.testing.assert_allclose(model.geom_size[0, :2], [20, 20])  # the original untouched
