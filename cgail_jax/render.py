"""Pictures of episodes: MJX states back to MuJoCo's ``MjData``, drawn by ``mujoco.Renderer``.

A deterministic episode runs on device (one jitted scan, ``rollout``) and keeps each step's
``qpos`` and ``qvel``; on the host each kept step is copied into an ``MjData``, forwarded, and
drawn offscreen from the task's tracking camera (``frames``). ``panels`` sets episodes side by
side; ``write_gif``, ``write_strip`` and ``write_mp4`` save them.

OpenGL: EGL where a GPU is, OSMesa on a CPU (``default_gl``); ``MUJOCO_GL`` overrides.
System packages (Debian): ``libosmesa6`` for OSMesa; ``libegl1`` and ``libgl1`` for EGL
(with ``libegl-mesa0`` it renders on a CPU too).
"""

from __future__ import annotations

import contextlib
import copy
import ctypes.util
import importlib
import os
import warnings
from pathlib import Path
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco.rendering.classic import gl_context

from cgail_jax import evaluation
from cgail_jax.envs import EPISODE_LENGTH

GL_BACKENDS = ("egl", "osmesa")
GL_PACKAGES = {"egl": "libegl1 libgl1 libegl-mesa0", "osmesa": "libosmesa6"}
TRACK_CAMERA = "track"  # every brax task's XML has one, following the centre of mass


class RenderError(RuntimeError):
  """No OpenGL the offscreen renderer can use, or a task with nothing to draw."""


def default_gl() -> str:
  """``MUJOCO_GL`` if set, else EGL where an NVIDIA GPU is, else OSMesa where its library
  is found, else EGL (Mesa's EGL draws on a CPU too)."""
  chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
  if chosen:
    return chosen
  if os.path.exists("/dev/nvidiactl"):
    return "egl"
  return "osmesa" if ctypes.util.find_library("OSMesa") else "egl"


def _missing_gl(backend: str, cause: BaseException) -> RenderError:
  other = "osmesa" if backend == "egl" else "egl"
  first = (str(cause).strip().splitlines() or [type(cause).__name__])[0]
  return RenderError(
      f"no OpenGL for MuJoCo's offscreen renderer (MUJOCO_GL={backend}: {first}); on "
      f"Debian: apt-get install {GL_PACKAGES[backend]}, or try MUJOCO_GL={other}")


def renderer(model: mujoco.MjModel, height: int, width: int,
             backend: str | None = None) -> mujoco.Renderer:
  """A ``mujoco.Renderer`` on ``backend`` (``default_gl()`` when None); ``RenderError``
  naming the system packages when that GL cannot be loaded or opened."""
  backend = backend or default_gl()
  if backend not in GL_BACKENDS:
    raise RenderError(f"MUJOCO_GL={backend} cannot render offscreen without a display; "
                      f"use one of {', '.join(GL_BACKENDS)}")
  try:
    context = importlib.import_module(f"mujoco.{backend}").GLContext
  except Exception as e:  # ImportError, OSError, PyOpenGL's errors: the library is absent
    raise _missing_gl(backend, e) from e
  # MuJoCo reads MUJOCO_GL once, when mujoco is first imported (any MJX task imports it long
  # before a picture is asked for), and falls back to GLFW, which needs a display: so the
  # context class chosen here is handed to the Renderer for its construction only.
  saved = getattr(gl_context, "GLContext", None)
  gl_context.GLContext = context
  try:
    return mujoco.Renderer(model, height, width)
  except Exception as e:  # the library loads but opens no context (no device, no driver)
    raise _missing_gl(backend, e) from e
  finally:
    gl_context.GLContext = saved


class Episode(NamedTuple):
  """One episode's states: ``qpos`` float32 [T+1, nq], ``qvel`` [T+1, nv] (every step,
  the first reset included), ``length`` int (steps before termination or the limit),
  ``ret`` float (the episode return)."""
  qpos: np.ndarray
  qvel: np.ndarray
  length: int
  ret: float


def rollout(env, policy_fn: evaluation.PolicyFn, key,
            episode_length: int = EPISODE_LENGTH) -> Episode:
  """One episode of ``policy_fn`` on ``env`` (unbatched MJX, ``envs.make``), its states
  brought to the host and cut at the first termination."""

  def step(carry, step_key):
    state, alive = carry
    action = policy_fn(state.obs[None], step_key)[0]
    nstate = env.step(state, action)
    alive = alive * (1.0 - nstate.done)
    return (nstate, alive), (nstate.pipeline_state.qpos, nstate.pipeline_state.qvel,
                             nstate.reward, alive)

  @jax.jit
  def run(key):
    k_reset, k_act = jax.random.split(key)
    state = env.reset(k_reset)
    _, (qpos, qvel, reward, alive) = jax.lax.scan(
        step, (state, jnp.float32(1.0)), jax.random.split(k_act, episode_length))
    first = state.pipeline_state
    qpos = jnp.concatenate([first.qpos[None], qpos])
    qvel = jnp.concatenate([first.qvel[None], qvel])
    # the step that terminates counts (its reward is paid), the ones after it do not
    ran = jnp.concatenate([jnp.ones(1), alive[:-1]])
    return qpos, qvel, jnp.sum(ran), jnp.sum(reward * ran)

  qpos, qvel, length, ret = jax.device_get(run(key))
  length = int(length)
  return Episode(np.asarray(qpos[:length + 1]), np.asarray(qvel[:length + 1]), length,
                 float(ret))


def wide_floor(model: mujoco.MjModel, scale: float = 50.0) -> mujoco.MjModel:
  """A copy of ``model`` whose floor planes are drawn ``scale`` times wider, with the same
  checker squares: brax's floors are drawn 20-40 m wide and a running expert leaves them
  within an episode. A plane collides as infinite whatever its size: only the picture moves."""
  model = copy.copy(model)  # MjModel's copy is a deep one
  scaled = set()
  for g in np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE):
    if model.geom_size[g, 0] > 0:  # 0: drawn infinite already
      model.geom_size[g, :2] *= scale
      mat = int(model.geom_matid[g])
      if mat >= 0 and mat not in scaled and not model.mat_texuniform[mat]:
        model.mat_texrepeat[mat] *= scale
        scaled.add(mat)
  return model


def frames(model: mujoco.MjModel, episode: Episode, height: int = 180, width: int = 240,
           every: int = 1, backend: str | None = None) -> list[np.ndarray]:
  """Every ``every``-th state of ``episode`` drawn as uint8 [height, width, 3], from the
  model's tracking camera (the default free camera where it has none), on a floor that
  does not end (``wide_floor``)."""
  model = wide_floor(model)
  camera = TRACK_CAMERA if mujoco.mj_name2id(
      model, mujoco.mjtObj.mjOBJ_CAMERA, TRACK_CAMERA) >= 0 else -1
  data = mujoco.MjData(model)
  out = []
  with contextlib.closing(renderer(model, height, width, backend)) as r:
    for t in range(0, len(episode.qpos), every):
      data.qpos[:], data.qvel[:] = episode.qpos[t], episode.qvel[t]
      mujoco.mj_forward(model, data)
      r.update_scene(data, camera)
      out.append(r.render().copy())
  return out


def panels(columns: Sequence[Sequence[np.ndarray]], labels: Sequence[str],
           axis: int = 1) -> list[np.ndarray]:
  """Sequences of frames (one per episode, same frame size) set side by side (``axis`` 1;
  0: one above the other), each under its label; a sequence that ended early holds its
  last frame, darkened."""
  from PIL import Image, ImageDraw
  n = max(len(c) for c in columns)
  out = []
  for t in range(n):
    tiles = []
    for column, label in zip(columns, labels):
      tile = column[min(t, len(column) - 1)]
      if t >= len(column):
        tile = (tile * 0.55).astype(np.uint8)
      image = Image.fromarray(tile)
      draw = ImageDraw.Draw(image)
      draw.rectangle((0, 0, image.width, 13), fill=(0, 0, 0))
      draw.text((3, 1), label, fill=(255, 255, 255))
      if t >= len(column):
        draw.rectangle((0, image.height - 13, 80, image.height), fill=(0, 0, 0))
        draw.text((3, image.height - 12), "episode ended", fill=(255, 255, 255))
      tiles.append(np.asarray(image))
    out.append(np.concatenate(tiles, axis=axis))
  return out


def write_gif(path, frames_: Sequence[np.ndarray], fps: float) -> Path:
  """An animated GIF, looping, one shared palette (smaller, no flicker between frames)."""
  from PIL import Image
  images = [Image.fromarray(f) for f in frames_]
  palette = images[len(images) // 2].quantize(colors=128, method=Image.Quantize.MEDIANCUT)
  images = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
  images[0].save(path, save_all=True, append_images=images[1:], loop=0, optimize=True,
                 duration=round(1000 / fps))
  return Path(path)


def write_strip(path, columns: Sequence[Sequence[np.ndarray]], labels: Sequence[str],
                count: int = 6, span: int | None = None) -> Path:
  """One PNG, for places that show no animation: a row per episode, ``count`` moments
  evenly spaced through the first ``span`` frames (default: the longest episode's), left
  to right."""
  from PIL import Image
  stacked = panels(columns, labels, axis=0)[:span]
  picks = np.linspace(0, len(stacked) - 1, min(count, len(stacked))).round().astype(int)
  gap = np.full((stacked[0].shape[0], 4, 3), 255, np.uint8)
  row = [x for i in picks for x in (stacked[i], gap)][:-1]
  Image.fromarray(np.concatenate(row, axis=1)).save(path, optimize=True)
  return Path(path)


def write_mp4(path, frames_: Sequence[np.ndarray], fps: float) -> Path:
  """An H.264 MP4 through the ffmpeg that ``imageio-ffmpeg`` ships."""
  import imageio_ffmpeg
  height, width = frames_[0].shape[:2]
  writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, codec="libx264",
                                       pix_fmt_out="yuv420p", macro_block_size=2,
                                       output_params=["-loglevel", "error"])
  with warnings.catch_warnings():
    # JAX warns of any fork; ffmpeg's is a fork straight into exec, which is safe
    warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
    writer.send(None)  # the generator starts ffmpeg on its first send
  for f in frames_:
    writer.send(np.ascontiguousarray(f))
  writer.close()
  return Path(path)


class RunPolicy(NamedTuple):
  """A run's trained policy, as ``run_policy`` restores it."""
  task: str
  label: str  # which run of the sweep: "k=1,seed=0"
  algo: str
  chunk: int  # the checkpoint's chunk
  env_steps: int | None  # metrics.csv's env_steps at that chunk (None: no row)
  policy_fn: evaluation.PolicyFn
  solver: dict | None  # config.json's MJX solver settings


def pick_run(labels: Sequence[str], k: float | None = None, seed: int | None = None,
             alpha: float | None = None) -> int:
  """The index of the one run in ``labels`` ("k=1,seed=0", "k=1,alpha=-2,seed=0") that
  matches every given value; the first run when none is given."""
  wanted = {n: v for n, v in (("k", k), ("alpha", alpha), ("seed", seed)) if v is not None}
  fields = [{n: float(v) for n, v in (p.split("=") for p in label.split(","))}
            for label in labels]
  found = [i for i, f in enumerate(fields)
           if all(f.get(n) == float(v) for n, v in wanted.items())]
  if not found or (wanted and len(found) > 1):
    what = ", ".join(f"{n}={v:g}" for n, v in wanted.items())
    raise ValueError(f"{'no' if not found else 'more than one'} run with {what}; this sweep's "
                     f"runs: {' '.join(labels)}")
  return found[0]


def run_policy(path, k: float | None = None, seed: int | None = None,
               alpha: float | None = None) -> RunPolicy:
  """The policy of one run of the sweep in run directory ``path``, from its latest
  checkpoint (the vmapped state of every run; this run's slice of it)."""
  from cgail_jax import envs
  from cgail_jax.data import demos
  from cgail_jax.host import build, records, rundir, settings, sharding
  run = rundir.RunDir.open(path)
  config = records.migrate(run.config)
  cfg = records.flags_from(config)
  labels = config["runs"]
  index = pick_run(labels, k, seed, alpha)
  expert_data = demos.load(cfg.env, cfg.demos).replace(meta={})
  spec = envs.task_spec(cfg.env)
  env = envs.make(cfg.env, fixed_horizon=bool(config.get("fixed_horizon")) and spec.terminates)
  alg = build.build(settings.resolve(cfg), env, expert_data)
  # the template's shapes only (no compile): the runs padded to the devices, as saved
  padded = sharding.padded_runs(len(labels), config.get("devices", 1))
  keys = jax.ShapeDtypeStruct((padded, 2), jnp.uint32)
  state = jax.eval_shape(jax.vmap(alg.init, in_axes=(0, None)), keys, expert_data)
  chunk, tree = run.restore_checkpoint({"state": state, "key": keys})
  mine = jax.tree.map(lambda x: jnp.asarray(x[index]), tree["state"])
  steps = rundir.read_metrics(run.path).get("env_steps", [])
  env_steps = int(steps[min(chunk, len(steps)) - 1]) if steps else None
  return RunPolicy(cfg.env, labels[index], cfg.algo, chunk, env_steps, alg.policy_fn(mine),
                   config.get("solver"))


def check_gl(backend: str | None = None) -> str:
  """Opens and closes a tiny renderer on ``backend``: a missing GL is reported before any
  episode is compiled. Returns the backend."""
  backend = backend or default_gl()
  model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
  renderer(model, 8, 8, backend).close()
  return backend
