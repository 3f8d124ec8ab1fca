"""Videos of a run's policy beside the expert: deterministic episodes drawn by MuJoCo.

  python experiments/render.py --run runs/hopper-cgail-...            # first run of the sweep
  python experiments/render.py --run runs/hopper-cgail-... --k 10 --seed 1
  python experiments/render.py --expert data/experts/hopper           # the expert alone
  MUJOCO_GL=egl python experiments/render.py --run ...                # override the GL

Writes rollout.mp4, rollout.gif and rollout_strip.png (a row of six moments per episode,
spread over the first episode, for places that show no animation) to --out (default: RUNDIR/render, or renders/<task>-expert). OpenGL is
EGL where a GPU is and OSMesa on a CPU (Debian: apt-get install libosmesa6; EGL: libegl1
libgl1 libegl-mesa0); a missing one is reported before anything is compiled.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Annotated

import jax

from cgail_jax import checkpoint, envs, render
from cgail_jax.data import experts
from cgail_jax.envs import solver as solver_lib
from cgail_jax.host import cli, compile_cache, rundir
from cgail_jax.host.config import DEFAULT_IN_DOC

ALGO_NAMES = {"cgail": "C-GAIL", "gail": "GAIL", "airl": "AIRL", "bc": "BC", "dagger": "DAgger"}


@dataclasses.dataclass
class Config:
  run: Path | None = None
  """Run directory (experiments/run.py's) whose policy is drawn, from its latest checkpoint."""
  expert: Annotated[Path | None, DEFAULT_IN_DOC] = None
  """Expert directory drawn beside it (default: data/experts/<the run's task>)."""
  no_expert: bool = False
  """Draw the run's policy alone."""
  k: Annotated[float | None, DEFAULT_IN_DOC] = None
  """Which run of the sweep: its k (with --seed, --alpha); default the first run."""
  seed: int | None = None
  """Which run of the sweep: its seed."""
  alpha: float | None = None
  """Which run of the sweep: its alpha (a sweep over the generator controller)."""
  out: Annotated[Path | None, DEFAULT_IN_DOC] = None
  """Output directory (default: RUNDIR/render, or renders/<task>-expert)."""
  episode_seed: int = 0
  """Key of the episodes' initial states (the same for the policy and the expert)."""
  max_steps: int = 1000
  """Steps per episode at most (and at most the task's time limit, 1000 unless it says)."""
  fps: float = 25.0
  """Frames per second of the video: every round(1 / (fps * dt))-th step is drawn."""
  width: int = 240
  """Width of one panel in pixels."""
  height: int = 180
  """Height of one panel in pixels."""
  gl: Annotated[str | None, DEFAULT_IN_DOC] = None
  """OpenGL backend, egl or osmesa (default: MUJOCO_GL, else EGL on a GPU, OSMesa on a CPU)."""
  mp4: bool = True
  """Also write rollout.mp4 (needs imageio-ffmpeg)."""
  compile_cache: compile_cache.Flag = True


def main(cfg: Config) -> None:
  if cfg.run is None and cfg.expert is None:
    raise ValueError("nothing to draw: pass --run RUNDIR, --expert DIR or both")
  task = task_of(cfg)
  spec = envs.task_spec(task)
  if not spec.mjx:
    raise render.RenderError(f"task {task} is not simulated by MuJoCo: nothing to draw")
  backend = render.check_gl(cfg.gl)  # before seconds of loading and minutes of compiling

  episodes = []  # (label, make_env, policy_fn)
  if cfg.run is not None:
    policy = render.run_policy(cfg.run, cfg.k, cfg.seed, cfg.alpha)
    settings = solver_lib.SolverSettings(**policy.solver) if policy.solver else "tuned"
    name = f"{ALGO_NAMES.get(policy.algo, policy.algo)} {policy.label.replace(',', ' ')}"
    trained = f" after {policy.env_steps:,} env steps" if policy.env_steps else ""
    print(f"{cfg.run}: {name}{trained} (chunk {policy.chunk})")
    episodes.append((name, lambda: envs.make(task, settings), policy.policy_fn))
  if cfg.expert is not None or not cfg.no_expert:
    expert = experts.load(task, cfg.expert)
    episodes.append(("expert", lambda: envs.make(task, expert.solver_settings),
                     expert.policy_fn()))

  columns, labels = [], []
  key = jax.random.PRNGKey(cfg.episode_seed)  # one start state for every episode
  for label, make_env, policy_fn in episodes:
    env = make_env()
    every = max(1, round(1.0 / (cfg.fps * float(env.dt))))
    episode = render.rollout(env, policy_fn, key, min(cfg.max_steps, spec.episode_length))
    columns.append(render.frames(envs.mj_model(env), episode, cfg.height, cfg.width, every,
                                 backend))
    labels.append(label)
    print(f"{task} {label}: return {episode.ret:.1f} over {episode.length} steps")
  fps = 1.0 / (every * float(env.dt))
  video = render.panels(columns, labels)
  out = cfg.out or (cfg.run / "render" if cfg.run is not None
                    else Path("renders") / f"{envs.file_name(task)}-expert")
  out.mkdir(parents=True, exist_ok=True)
  written = [render.write_gif(out / "rollout.gif", video, fps),
             # the moments of the run's episode, which may end long before the expert's
             render.write_strip(out / "rollout_strip.png", columns, labels,
                                span=len(columns[0]))]
  if cfg.mp4:
    try:
      written.append(render.write_mp4(out / "rollout.mp4", video, fps))
    except ImportError:
      print("note: no rollout.mp4: imageio-ffmpeg is not installed", file=sys.stderr)
  for path in written:
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")


def task_of(cfg: Config) -> str:
  """The task drawn: the run's, else the expert's (expert.json), read before anything loads."""
  if cfg.run is not None:
    return rundir.RunDir.open(cfg.run).config["args"]["env"]
  return checkpoint.read_json(Path(cfg.expert) / experts.EXPERT_JSON)["task"]


def guarded(cfg: Config) -> int:
  try:
    return cli.guarded(lambda: main(cfg))
  except render.RenderError as e:
    print(f"error: {e}", file=sys.stderr)
    return cli.EXIT_USAGE


if __name__ == "__main__":
  sys.exit(guarded(cli.parse(Config, __doc__)))
