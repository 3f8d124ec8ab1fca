"""config.json of a ``run.py`` run: what it records of the run's ``Settings`` (its ``args``,
``recipe`` and ``hashes``), and ``migrate``, the one place where a config.json written by
older code is brought up to today's format, before a resume or any other reader uses it.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import jax

from cgail_jax import envs, provenance, recipes
from cgail_jax.data import demos
from cgail_jax.host import cli, rundir
from cgail_jax.host.config import RunConfig
from cgail_jax.host.settings import ADVERSARIAL, Settings

FORMAT = 1  # config.json's "format"; a record without one is format 0


def config_record(s: Settings, *, made_by: dict, iterations_per_chunk: int,
                  devices: int) -> dict:
  """A new run's config.json; ``made_by``: the session's commit and ``run_hashes``."""
  flags = s.flags
  return {"format": FORMAT, "args": args_record(s), "recipe": recipe_record(s),
          "runs": s.labels, "iterations_per_chunk": iterations_per_chunk,
          "observation_size": s.spec.observation_size, "action_size": s.spec.action_size,
          "demos": str(demos.demo_path(flags.env, flags.demos)), **made_by,
          "devices": devices, "fixed_horizon": s.fixed_horizon,
          "normalize_reward": s.normalize_reward, "solver": solver_record(flags.env),
          **recipe_from_record(flags.env, flags.recipe_from),
          "device": cli.device_description()}


def args_record(s: Settings) -> dict:
  """config.json's ``args``: the flags, with every recipe default they left open written out
  (the exact settings; a resume reads them back, whatever the recipes say by then)."""
  recipe = s.imitation
  flags = dataclasses.replace(
      s.flags, bc_learning_rate=s.bc.learning_rate, bc_batch_size=s.bc.batch_size,
      bc_entropy_weight=s.bc.entropy_weight, bc_l2_weight=s.bc.l2_weight,
      dagger_rounds_steps=s.dagger.bc_steps_per_round,
      disc_learning_rate=float(recipe.hparams.disc_learning_rate),
      disc_updates=recipe.adversarial.disc_updates,
      disc_batch_size=recipe.adversarial.disc_batch_size, init_from_bc=recipe.init_from_bc,
      policy_delay=int(recipe.hparams.ppo.policy_delay),
      staggered_starts=recipe.ppo.staggered_starts, matmul_precision=s.matmul_precision)
  return {k: (str(v) if isinstance(v, Path) else v)
          for k, v in dataclasses.asdict(flags).items()}


def recipe_record(s: Settings) -> dict:
  """config.json's ``recipe``: every setting of the adversarial learners' recipe."""
  recipe = s.imitation
  return {"ppo": dataclasses.asdict(recipe.ppo),
          "hparams": jax.tree.map(float, dataclasses.asdict(recipe.hparams)),
          "adversarial": dataclasses.asdict(recipe.adversarial),
          "total_steps": recipe.total_steps, "init_from_bc": recipe.init_from_bc,
          "matmul_precision": recipe.matmul_precision,
          "fixed_horizon": s.fixed_horizon, "normalize_reward": s.normalize_reward}


def conditions_record(s: Settings) -> dict:
  """What every row of a task shares whatever its algorithm: the task's recipes as the flags
  resolve them (imitation, BC, DAgger), its demos, evaluation episodes and seeds (the keys).
  Its ``provenance.json_hash`` is a run's ``recipe_hash``; the algorithm's own settings
  (algo, k, budget, chunks) are config.json's ``args``."""
  flags = s.flags
  imitation = recipe_record(s)
  del imitation["normalize_reward"]  # what the algorithm makes of the recipe, as is:
  imitation["fixed_horizon"] = s.imitation.fixed_horizon
  return {"env": flags.env, "imitation": imitation, "bc": dataclasses.asdict(s.bc),
          "dagger": dataclasses.asdict(s.dagger),
          "demos": str(demos.demo_path(flags.env, flags.demos)),
          "eval_episodes": flags.eval_episodes, "seeds": flags.seeds, "seed": flags.seed,
          "matmul_precision": s.matmul_precision}  # BC's, DAgger's too


def run_hashes(s: Settings) -> dict:
  """config.json's and eval.json's ``hashes``: the code, data (``provenance.source_hashes``)
  and ``conditions_record`` a run ran."""
  return {**provenance.source_hashes(),
          "recipe_hash": provenance.json_hash(conditions_record(s))}


def recipe_from_record(task: str, override: str | None = None) -> dict:
  """config.json's ``recipe_from`` for a task not built in: the built-in task whose
  recipes it trains with, and why (``envs.recipe_origin``); nothing for a built-in task."""
  if envs.task_spec(task).builtin:
    return {}
  base, why = envs.recipe_origin(task, override)
  return {"recipe_from": {"task": base, "why": why}}


def solver_record(task: str) -> dict | None:
  """The MJX solver settings ``task`` trains under (``envs.make``'s "tuned"; None for a
  task MJX does not simulate): config.json keeps them, as TUNED may move."""
  settings = envs.solver_lib.resolve(task, "tuned")
  return settings.as_dict() if settings is not None else None


def flags_from(config: dict) -> RunConfig:
  """The flags a config.json recorded (``migrate``d first)."""
  args = migrate(config)["args"]
  return RunConfig(**{k: (Path(v) if v is not None and k in ("demos", "out", "resume")
                          else v) for k, v in args.items()})


def recipe_changes(s: Settings, recorded: dict | None) -> list[str]:
  """The recipe settings whose value now differs from a run's recorded ``recipe`` (a
  ``migrate``d config.json's), as "name: recorded -> now"; empty when the run can resume
  unchanged, or recorded None (a run from before the recipe was recorded)."""
  if recorded is None:
    return []
  before = _flat(recorded)
  after = _flat(json.loads(json.dumps(recipe_record(s), default=str)))
  return [f"{k}: {before.get(k)!r} -> {after.get(k)!r}"
          for k in sorted(set(before) | set(after)) if before.get(k) != after.get(k)]


def _flat(tree, prefix=""):
  if isinstance(tree, dict):
    return {k: v for key in tree for k, v in _flat(tree[key], f"{prefix}{key}.").items()}
  return {prefix[:-1]: tree}


# Format 0 -> 1: recipe settings added after runs were recorded, with the value that
# reproduces what those runs did.
ADDED_SETTINGS = {("hparams", "ppo", "policy_delay"): 0.0, ("init_from_bc",): 0,
                  ("ppo", "staggered_starts"): False, ("matmul_precision",): None,
                  ("adversarial", "disc_input"): "state_action"}


def migrate(config: dict) -> dict:
  """A config.json (any format) in today's: a copy, with what older code left unrecorded
  filled in as those runs ran it, and every recorded value kept. Format 0 -> 1: ``args``
  gains the flags added since (``--recipe``: warm where the run was an adversarial learner
  warm-started by BC on a task with a warm recipe, the default then; ``--staggered-starts``:
  off, every env started at step 0; ``--init-from-bc``: 0, no warm start; any other: its
  default), loses those removed since, and the ``recipe`` gains ``ADDED_SETTINGS``."""
  config = copy.deepcopy(config)
  found = config.get("format", 0)
  if found > FORMAT:
    raise rundir.RunError(f"config.json is of format {found}, newer than this code's "
                          f"{FORMAT}: use the commit it names, {config.get('commit', '?')}")
  if found == FORMAT:
    return config
  args = config.get("args", {})
  if "recipe" not in args:
    warm = (args.get("env") in recipes.WARM_START and args.get("algo") in ADVERSARIAL
            and bool(args.get("init_from_bc")))
    args["recipe"] = "warm" if warm else "scratch"
  args.setdefault("staggered_starts", False)
  args.setdefault("init_from_bc", 0)
  fields = {f.name: f.default for f in dataclasses.fields(RunConfig)}
  config["args"] = {**fields, **{k: v for k, v in args.items() if k in fields}}
  for path, value in ADDED_SETTINGS.items():
    node = config.get("recipe")
    for key in path[:-1]:
      node = None if node is None else node.get(key)
    if node is not None:
      node.setdefault(path[-1], value)
  config["format"] = FORMAT
  return config
