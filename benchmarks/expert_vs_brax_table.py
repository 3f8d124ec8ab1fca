"""The table ``expert_vs_brax.py`` writes: brax's evaluations against the shipped expert's,
which brax number is the fair one, and every setting both ran with. ``run`` is that
script's ``ExpertRun`` (the expert's run read back from its expert.json)."""

from __future__ import annotations

import os

import jax

import common  # benchmarks/common.py, beside this script


def steps_per_update(settings: dict) -> int:
  return settings["batch_size"] * settings["unroll_length"] * settings["num_minibatches"]



def cpu_cores() -> int:
  """The cores this process may run on (1 under ``taskset -c 0``)."""
  return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def selection_note(run) -> str:
  chunk = run.selected_steps // run.chunk_steps
  if run.info.get("keep") == "best":
    return (f"The shipped expert is the best of its run's {run.chunks} chunks (chunk {chunk}, "
            f"chosen on {run.info['eval_episodes']}-episode evaluations, then re-evaluated on "
            f"fresh episodes), so the fair brax number is its best evaluation too; both are "
            f"given. brax's best is picked on the same episodes it is reported on, which "
            f"flatters it slightly.")
  return (f"The shipped expert is its run's last chunk ({chunk} of {run.chunks}), so brax's "
          f"evaluation at the same step count is the matching number; its best is given too.")


def difference_note(run, summary: dict) -> str:
  """Expert minus brax, and which brax number is the fair one."""
  last = summary["brax_last"]["steps"]
  if summary["brax_at_expert_steps"] is None:
    return (f"brax ran {last:,} env steps, short of the expert's selected {run.selected_steps:,}"
            f" (--total-steps): this is brax at a partial budget against the expert at its "
            f"whole one, not a comparison at the same step count. Expert minus brax's best: "
            f"{summary['expert_minus_brax_best']:+.1f}.")
  return (f"Expert minus brax: {summary['expert_minus_brax_best']:+.1f} against brax's best, "
          f"{summary['expert_minus_brax_at_expert_steps']:+.1f} against brax at the expert's "
          f"step count.\n\n{selection_note(run)}")


def table(run, curve: list, summary: dict, brax: dict, settings: dict, eval_episodes: int,
          seed: int) -> str:
  """The benchmark's Markdown: brax's curve, the comparison, and how both were run
  (``settings``: brax's ``train`` arguments, ``expert_vs_brax.brax_settings``)."""
  ms = lambda d: f"{d['mean']:.1f} ± {d['std']:.1f}"
  rows = [[f"{s:,}", f"{m:.1f} ± {sd:.1f}", f"{n:.0f}",
           "expert's selected step count" if s == run.selected_steps else ""]
          for s, m, sd, n in curve]
  out = common.markdown_table(["brax env steps", "brax return (mean ± std)",
                               "mean episode length", ""], rows)
  e, best, at = summary["expert"], summary["brax_best"], summary["brax_at_expert_steps"]
  here = brax["last_policy_here"]
  out += "\n\n" + common.markdown_table(["what", "env steps", "return (mean ± std)"], [
      ["brax PPO, best evaluation", f"{best['steps']:,}", ms(best)],
      ["brax PPO, at the expert's selected step count"
       + ("" if at is None or at["steps"] == run.selected_steps
          else " (the nearest evaluation)"),
       f"{run.selected_steps:,}" if at is None else f"{at['steps']:,}",
       "not reached" if at is None else ms(at)],
      ["brax PPO, last evaluation", f"{summary['brax_last']['steps']:,}",
       ms(summary["brax_last"])],
      ["brax PPO, last policy, evaluated here on the expert's episodes",
       f"{summary['brax_last']['steps']:,}", ms(here)],
      ["shipped expert, re-evaluated here", f"{run.selected_steps:,}", ms(e)],
      ["shipped expert, its expert.json", f"{run.selected_steps:,}",
       f"{run.info['eval_return_mean']:.1f} ± {run.info['eval_return_std']:.1f} "
       f"({run.info['eval_episodes']} episodes)"],
  ])
  if jax.devices()[0].platform == "cpu":
    where = f"on {cpu_cores()} CPU core(s)"
  else:
    where = f"on one {common.device_name()}"
  out += (
      f"\n\nEvery return: {eval_episodes} episodes of deterministic actions (brax: "
      f"num_eval_envs, deterministic_eval; the expert: its mean action, fresh episodes, key "
      f"{30_000 + seed}; brax's last policy is also evaluated that way, on the same "
      f"episodes, to check that both evaluations measure the same thing). "
      f"{difference_note(run, summary)}\n\n"
      f"Expert: `{run.info['command']}` (commit {run.info.get('commit')}, "
      f"{run.info.get('device')}); {run.chunks} chunks of {run.chunk_steps:,} env steps, "
      f"{run.total_steps:,} in all. brax: the same env (`cgail_jax.envs.make({run.task!r})` "
      f"with the expert.json's solver settings, {run.info.get('solver_settings')}), "
      f"{settings['num_envs']} envs, batch_size "
      f"{settings['batch_size']} x {settings['num_minibatches']} minibatches x unroll "
      f"{settings['unroll_length']} = {steps_per_update(settings):,} env steps per update "
      f"(ours: {run.config.steps_per_iteration:,}), num_updates_per_batch "
      f"{settings['num_updates_per_batch']}, learning rate {settings['learning_rate']}, "
      f"entropy cost {settings['entropy_cost']}, discount {settings['discounting']}, reward "
      f"scaling {settings['reward_scaling']}, clip {settings['clipping_epsilon']}, GAE lambda "
      f"{settings['gae_lambda']}, networks {settings['policy_hidden']} / "
      f"{settings['value_hidden']} {settings['activation']}; brax's defaults otherwise (tanh "
      f"Gaussian, per-minibatch advantages, its truncation handling, Adam eps 1e-8), seed "
      f"{seed}.\n\n"
      f"Wall times: brax {brax['wall_s']:.0f} s in all (its training {brax['train_s']:.0f} s "
      f"with compilation, its evaluations {brax['eval_s']:.0f} s) {where}; the expert's "
      f"re-evaluation {e['wall_s']:.0f} s with compilation. "
      f"The expert's own training time is not in expert.json (data/README.md gives it).")
  return out
