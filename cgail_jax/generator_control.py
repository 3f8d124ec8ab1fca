"""The generator's controller u2 (paper eq. 19; its loss, eq. 30) with an estimated expert.

The paper controls both players, u1 = -k (D - 1/2) on the discriminator (eq. 18) and u2 on
the policy (eq. 19), but trains with u1 only: u2 needs E = pi_E(a|s). Here E is a Gaussian
fitted to the demonstrations (``ExpertDensity``: the BC policy, smoothed), and u2 is a term
of PPO's minibatch loss (``control_loss``), on iff the traced gain alpha != 0.

From eq. 30 to a sampled loss (c = p(s), y = pi(a|s), D_p = the paper's D = 1 - ours):

1. Sign. Eq. 3 has the generator minimise V_2, but eqs. 13-17 let y ascend it (see
   ``dynamics``). PPO descends, and descending eq. 30 as printed runs the flow -u2, in which
   alpha (y/E - 1) is positive feedback for the alpha < 0 that Assumption 4.1 asks for. We
   keep what u2 is for instead of its sign. In the flow PPO runs,
   dy/dt = -c (log D_p + lam log y + lam) + u2' with
     u2' = c log(1/2) + c lam (log E + 1) + alpha_p (y/E - 1),
   z* = (1/2, E) is an equilibrium (u2's lam part, reflected, cancels the entropy term's
   descent drift) and the feedback is eq. 19's, sign included (alpha < 0: negative feedback).
   Minus its integral over y is the loss: per state, int pi (-lam log E) da
   - alpha/2 int pi^2 / E da, plus terms in int pi da = 1, dropped since they move no
   normalised policy. With PPO's entropy bonus the lam part makes lam KL(pi || E); the
   alpha part is -alpha/2 (1 + chi^2(pi || E)).
2. Sampling. Over rollout states and a ~ pi that is F = E[-lam log E - alpha/2 pi/E], and
   grad F = E[grad log pi * g] with g = dF/dpi = -lam log E - alpha pi/E (the square gives
   the 2). On a PPO minibatch (drawn from pi_old) the surrogate is
   mean(rho * sg(g - mean g)), rho = pi_theta / pi_old and g at the current pi: at theta_old
   its gradient is the score-function estimate of grad F, in later epochs an
   importance-weighted one. mean g is a baseline (no bias). In training rho is clipped as
   PPO clips it (6); at rho = 1, where the gradient is the estimate of grad F, clipped and
   unclipped agree, so lam still cancels the entropy bonus's drift there.
3. Densities. pi and E are densities of continuous actions, often > 1: the E in (0, 1] of
   eqs. 24-28 does not hold, and log E has no fixed sign or unit. g sees only the unit-free
   pi/E and, through the baseline, differences of log E between samples. The ratio is what
   blows up (a young policy acts where E has no mass): with l = log pi - log E clipped to
   [-M, M] (M = max_log_ratio), i.e. log E held within M of log pi,
     g = lam (clip(l) - log pi) - alpha exp(clip(l)).
   g is finite whatever E says. A clipped sample's cost no longer depends on E, so u2 acts
   through the samples where pi/E is within e^M of 1 and falls silent far from E, as the
   paper's linear feedback, derived about z*, is local (``gen_control/clip_fraction`` says
   how often). The demos are deterministic, so the fitted std shrinks to the mean's
   residual; E is smoothed by a Gaussian kernel (variance std^2 + smoothing_std^2).
4. alpha = 0. u2's lam part has no gain of its own (eq. 19 ties it to the entropy
   coefficient), so u2 is on iff alpha != 0: g is replaced by 0 with ``jnp.where`` (no
   0 * inf), and loss and gradient are exactly those of D-only controlled GAIL.
5. Weights. The sampled loss weights a state by its visitation, as all of PPO's loss does,
   so the term's pointwise derivative is c (-lam log E - alpha y/E): eq. 19's alpha is
   alpha_p = c * alpha here. lam is PPO's entropy_cost.
6. Trust region. Unclipped, the term runs away: |g| reaches alpha e^M ~ 15 against
   advantages normalised to 1, and over PPO's epochs the policy moves far from pi_old
   (the run that showed it: docs/history.md). ``adversarial`` therefore passes PPO's
   clip_eps: the term is PPO's clipped surrogate with -c as its advantage.

Stability. ``assumption_4_1`` checks the paper's region (with alpha_p = c alpha; c = 1
unless given), which is derived for the paper's ascent flow. In the flow above the Jacobian
at z* is [[-8cE - k, 2c], [-2c, (alpha_p - c lam)/E]], Hurwitz for every E in (0, 1] iff
alpha_p <= c lam (k >= 0; ``implemented_flow_stable``): Assumption 4.1, which needs
alpha_p < -c lam, lies inside that region.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
from flax import struct

from cgail_jax import networks
from cgail_jax.data import demos
from cgail_jax.baselines.bc import BC, BCConfig, BCHParams
from cgail_jax.normalization import RunningStats, masked_mean


@dataclasses.dataclass(frozen=True)
class GeneratorControlConfig:
  """Static settings of u2: how E is fitted and where the density ratio is clipped."""

  fit_steps: int = 10_000
  """BC steps fitting E to the demonstrations."""
  batch_size: int = 256
  learning_rate: float = 1e-3
  policy_hidden: Sequence[int] | None = None
  """Hidden sizes of E's mean network; None: the PPO policy's."""
  smoothing_std: float = 0.05
  """Gaussian kernel E is smoothed with: its variance is the fit's plus this squared."""
  max_log_ratio: float = 5.0
  """M: log(pi/E) is clipped to [-M, M] in the cost."""
  seed: int = 0
  """Key of the fit: one E for every run of a sweep, so runs differ in alpha, not in E."""

  def validate(self) -> None:
    if self.fit_steps < 1:
      raise ValueError(f"fit_steps must be >= 1, got {self.fit_steps}")
    if not self.smoothing_std >= 0:
      raise ValueError(f"smoothing_std must be >= 0, got {self.smoothing_std}")
    if not self.max_log_ratio > 0:
      raise ValueError(f"max_log_ratio must be > 0, got {self.max_log_ratio}")


@struct.dataclass
class ExpertDensity:
  """E(a|s): a diagonal Gaussian fitted to the demonstrations, smoothed, squashed as the
  learner's policy (``policy.action_squash``; with tanh the Gaussian is of atanh(a))."""

  params: Any                    # GaussianPolicy variables, fitted by BC
  obs_stats: RunningStats        # the demonstrations' statistics (BC's normaliser)
  policy: networks.GaussianPolicy = struct.field(pytree_node=False)
  smoothing_std: float = struct.field(pytree_node=False, default=0.0)

  def mean_log_std(self, obs):
    """Mean and log std of E(.|s) for raw obs float32 [..., obs]; each [..., act]."""
    mean, log_std = self.policy.apply(self.params, self.obs_stats.normalize(obs))
    if self.smoothing_std > 0:
      log_std = 0.5 * jnp.logaddexp(2.0 * log_std, 2.0 * jnp.log(self.smoothing_std))
    return mean, log_std

  def log_prob(self, obs, action):
    """log E(action | obs): raw obs float32 [..., obs], env actions [..., act] -> float32
    [...], the env-space density of E's squash (``networks.env_log_prob``)."""
    mean, log_std = self.mean_log_std(obs)
    return networks.env_log_prob(mean, log_std, action, self.policy.action_squash)

  def log_prob_of_sample(self, obs, raw_action):
    """log E of the env action a raw Gaussian sample [..., act] becomes, float32 [...]: the
    Gaussian's at the sample (clip, as pi's in PPO); for tanh, the env-space density of
    tanh(raw), exactly (no clip to 1 - eps): Gaussian(raw) - ``networks.tanh_log_det``."""
    mean, log_std = self.mean_log_std(obs)
    log_prob = networks.gaussian_log_prob(mean, log_std, raw_action)
    if self.policy.action_squash == "tanh":
      log_prob = log_prob - networks.tanh_log_det(raw_action)
    return log_prob


def fit_expert_density(expert: demos.ExpertData, bc: BC, key, steps: int,
                       hparams: BCHParams = BCHParams(),
                       smoothing_std: float = 0.0) -> tuple[ExpertDensity, dict]:
  """E fitted by ``steps`` BC steps on ``expert``. Returns (density, metrics of the last
  step, float32 [] each)."""
  k_init, k_fit = jax.random.split(key)

  @jax.jit
  def fit(k_init, k_fit, expert):
    state = bc.init(k_init, expert)
    state, metrics = bc.train_steps(hparams.as_arrays(), state, k_fit, expert, steps)
    return state, jax.tree.map(lambda m: m[-1], metrics)

  state, metrics = fit(k_init, k_fit, expert)
  return ExpertDensity(state.params, state.obs_stats, bc.policy, smoothing_std), metrics


def fit_for_policy(config: GeneratorControlConfig, expert: demos.ExpertData,
                   policy: networks.GaussianPolicy, normalize_observations: bool = True
                   ) -> ExpertDensity:
  """E for a learner whose policy module is ``policy`` (its network unless overridden)."""
  config.validate()
  hidden = policy.hidden_sizes if config.policy_hidden is None else config.policy_hidden
  bc = BC.create(BCConfig(batch_size=config.batch_size, policy_hidden=tuple(hidden),
                          activation=policy.activation, policy_std=policy.std_mode,
                          policy_min_std=policy.min_std, policy_init_std=policy.init_std,
                          action_squash=policy.action_squash,
                          normalize_observations=normalize_observations), policy.action_size)
  density, _ = fit_expert_density(expert, bc, jax.random.PRNGKey(config.seed),
                                  config.fit_steps, BCHParams(learning_rate=config.learning_rate),
                                  config.smoothing_std)
  return density


def control_cost(log_pi, log_expert, alpha, lam, max_log_ratio):
  """g = dF/dpi at each sample, the log ratio clipped to [-M, M] (module docstring, 3).

  log_pi, log_expert: float32 [N]; alpha, lam: traced []; max_log_ratio: float.
  Returns float32 [N].
  """
  log_ratio = jnp.clip(log_pi - log_expert, -max_log_ratio, max_log_ratio)
  return lam * (log_ratio - log_pi) - alpha * jnp.exp(log_ratio)


def control_loss(log_prob, old_log_prob, log_expert, alpha, lam, max_log_ratio,
                 clip_eps=None, weight=None):
  """u2 as a surrogate on one PPO minibatch, to be minimised (module docstring, 2-4, 6).

  Args:
    log_prob: log pi_theta(a|s), differentiable, float32 [N].
    old_log_prob: log pi_old(a|s) of the acting policy, float32 [N].
    log_expert: log E(a|s), float32 [N].
    alpha: traced gain []; 0 makes loss and gradient exactly 0.
    lam: traced [], PPO's entropy_cost.
    max_log_ratio: float, M.
    clip_eps: PPO's clip (traced [] or float): the surrogate is PPO's pessimistic clipped
      one, mean(max(rho c, clip(rho, 1 - eps, 1 + eps) c)) for the centred cost c, so u2
      moves pi no further from pi_old per iteration than the advantages may. None: the
      unclipped mean(rho c). Both have the same value and gradient at rho = 1.
    weight: optional bool [N], False for a sample left out of the means (a non-finite
      step, ``ppo_loss``'s).

  Returns:
    (loss, metrics) with metrics keyed ``gen_control/...``.
  """
  log_pi = jax.lax.stop_gradient(log_prob)
  cost = control_cost(log_pi, log_expert, alpha, lam, max_log_ratio)
  cost = jnp.where(alpha != 0, cost, 0.0)
  mean_of = lambda x: masked_mean(x, weight)
  centred = jax.lax.stop_gradient(cost - mean_of(cost))
  ratio = jnp.exp(log_prob - old_log_prob)
  surrogate = ratio * centred
  if clip_eps is not None:
    surrogate = jnp.maximum(surrogate, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * centred)
  loss = mean_of(surrogate)
  log_ratio = log_pi - log_expert
  metrics = {
      "gen_control/loss": loss,
      "gen_control/cost": mean_of(cost),
      # on the first epoch, an estimate of KL(pi || E), whether u2 is on or not
      "gen_control/log_ratio": mean_of(log_ratio),
      "gen_control/clip_fraction": mean_of(jnp.abs(log_ratio) > max_log_ratio),
  }
  return loss, metrics


def policy_term(alpha, lam, max_log_ratio, clip_eps=None) -> Callable:
  """``control_loss`` with its scalars bound: the ``policy_term`` hook of ``ppo_loss``."""
  return lambda log_prob, old_log_prob, log_expert, weight=None: control_loss(
      log_prob, old_log_prob, log_expert, alpha, lam, max_log_ratio, clip_eps, weight)


def assumption_4_1_parts(k: float, alpha: float, lam: float, c: float = 1.0) -> dict:
  """Assumption 4.1's conditions ("k>0", "a", "b", "c") at alpha_p = c * alpha; bools."""
  from cgail_jax import dynamics  # diffrax, which it imports, is slow to import

  parts = dynamics.assumption_4_1_parts(dynamics.Params(c=c, lam=lam, k=k, alpha=c * alpha))
  return {name: bool(v) for name, v in parts.items()}


def assumption_4_1(k: float, alpha: float, lam: float, c: float = 1.0) -> bool:
  """Whether (k, alpha, lam) lies in the region Theorem 4.2 covers (c = p(s))."""
  return all(assumption_4_1_parts(k, alpha, lam, c).values())


def implemented_flow_stable(k: float, alpha: float, lam: float, c: float = 1.0) -> bool:
  """Whether z* is asymptotically stable for every E in (0, 1] in the flow PPO runs."""
  return k >= 0 and c * alpha <= c * lam


def region_warning(points: Sequence[tuple[float, float]], lam: float, c: float = 1.0
                   ) -> str | None:
  """One line on the (k, alpha) points with alpha != 0 outside Assumption 4.1, else None."""
  outside = []
  for k, alpha in points:
    if alpha == 0:
      continue
    parts = assumption_4_1_parts(k, alpha, lam, c)
    if not all(parts.values()):
      failed = ",".join(name for name, ok in parts.items() if not ok)
      flow = "" if implemented_flow_stable(k, alpha, lam, c) else ", unstable as run"
      outside.append(f"(k={k:g}, alpha={alpha:g}: fails {failed}{flow})")
  if not outside:
    return None
  return (f"Theorem 4.2 does not cover {' '.join(outside)}: outside Assumption 4.1 with "
          f"lambda = entropy cost {lam:g}, c = {c:g}; the flow PPO runs is stable at z* "
          f"iff alpha <= lambda (see cgail_jax/generator_control.py)")
