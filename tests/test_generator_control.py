"""The generator's controller u2 (cgail_jax.generator_control): alpha = 0 changes nothing, the
sampled term's gradient is eq. 19's u2 on the one-step model, the flow it runs is stable where
the docstring says, the fitted expert density matches a known Gaussian expert, and run.py's
--alpha grid, warning and errors."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cgail_jax import envs, evaluation, networks
from cgail_jax.data import demos
from cgail_jax.host import cli, runner
from cgail_jax import dynamics as dy
from cgail_jax import generator_control as gc
from cgail_jax.adversarial import Adversarial, AdversarialConfig, AdversarialHParams
from cgail_jax.baselines import BC, BCConfig, BCHParams
from cgail_jax.host.config import RunConfig
from cgail_jax.envs.probe import PointMass
from cgail_jax.ppo import PPO, PPOConfig, PPOHParams, ppo_loss
from cgail_jax.step import make_chunk

EPISODE = 50


# --- the loss term ---------------------------------------------------------------------------

def minibatch(n=64, seed=0):
  r = np.random.default_rng(seed)
  f = lambda *s: jnp.asarray(r.normal(size=s), jnp.float32)
  return dict(obs=f(n, 3), raw_action=f(n, 2), old_log_prob=f(n) - 2.0, advantages=f(n),
              targets=f(n))


def test_alpha_zero_leaves_ppo_loss_and_gradient_unchanged():
  ac = networks.make_actor_critic(2, (8,), (8,))
  params = ac.init(jax.random.PRNGKey(0), 3)
  batch = minibatch()
  hp = PPOHParams().as_arrays()
  # log E of +-inf (no mass; a degenerate density) must not leak NaN through alpha = 0
  log_expert = jnp.asarray(np.random.default_rng(1).normal(size=64) * 50.0, jnp.float32)
  log_expert = log_expert.at[:2].set(jnp.array([-jnp.inf, jnp.inf]))

  plain = jax.jit(jax.value_and_grad(
      lambda p: ppo_loss(p, ac, hparams=hp, **batch)[0]))

  @jax.jit
  def controlled(p, alpha):
    term = gc.policy_term(alpha, hp.entropy_cost, 5.0)
    return jax.value_and_grad(lambda q: ppo_loss(q, ac, hparams=hp, policy_term=term,
                                                 term_data=log_expert, **batch)[0])(p)

  loss0, grad0 = plain(params)
  loss1, grad1 = controlled(params, jnp.float32(0.0))
  np.testing.assert_array_equal(loss1, loss0)
  jax.tree.map(np.testing.assert_array_equal, grad1, grad0)
  # on, it changes the gradient and stays finite (the log ratio is clipped)
  loss2, grad2 = controlled(params, jnp.float32(-0.5))
  assert np.isfinite(loss2) and all(np.all(np.isfinite(g)) for g in jax.tree.leaves(grad2))
  assert not np.allclose(grad2["policy"]["params"]["log_std"],
                         grad0["policy"]["params"]["log_std"])


# --- the one-step model (dynamics.py) --------------------------------------------------------

def u2_as_run(z, p):
  """eq. 19's u2 in the flow PPO runs: the lam part reflected, the alpha feedback kept."""
  u2_0 = dy.generator_control(z, p.replace(alpha=0.0))
  return -u2_0 + (dy.generator_control(z, p) - u2_0)


def flow_as_run(z, p):
  """D ascends V_D with u1 (eq. 16); pi descends V_pi (eq. 3) with ``u2_as_run``."""
  f = dy.gail_field(z, p)
  return jnp.stack([f[..., 0] + dy.discriminator_control(z, p),
                    -f[..., 1] + u2_as_run(z, p)], axis=-1)


def one_step_descent(y, E, c, lam, alpha_p, max_log_ratio=50.0):
  """-c dL/dy(a) of the sampled term, for one state of probability c and actions a with
  pi(a) = y(a) = m(a) / N: the minibatch holds m(a) copies of a, i.e. exact expectations."""
  m = np.rint(y * 20).astype(int)
  assert np.allclose(m / 20, y)
  idx = jnp.asarray(np.repeat(np.arange(len(y)), m))
  log_y0 = jnp.log(jnp.asarray(y))

  def loss(y):
    return gc.control_loss(jnp.log(y)[idx], log_y0[idx], jnp.log(jnp.asarray(E))[idx],
                           alpha_p / c, lam, max_log_ratio)[0]

  return -c * np.asarray(jax.grad(loss)(jnp.asarray(y)))


def assert_equal_up_to_a_constant(a, b, atol=1e-9):
  d = np.asarray(a) - np.asarray(b)
  assert np.ptp(d) < atol, (a, b)


def test_term_gradient_is_u2_of_eq_19_on_the_one_step_model():
  with jax.enable_x64(True):
    y = np.array([1, 2, 3, 4, 10]) / 20.0
    E = np.array([0.3, 0.1, 0.2, 0.25, 0.15])
    c, lam, alpha_p = 0.7, 0.5, -2.0
    p = dy.Params(c=c, E=E, lam=lam, k=1.0, alpha=alpha_p)
    z = np.stack([np.full_like(y, 0.5), y], -1)
    # functional derivatives move a normalised pi only through their differences in a
    assert_equal_up_to_a_constant(one_step_descent(y, E, c, lam, alpha_p), u2_as_run(z, p))
    # without lam, what is left is eq. 19's feedback alpha (y/E - 1), sign included
    assert_equal_up_to_a_constant(one_step_descent(y, E, c, 0.0, alpha_p),
                                  dy.generator_control(z, p.replace(lam=0.0)))
    # at pi = E the descent flow of V_pi plus the term is constant in a: z* is an
    # equilibrium on the simplex; without the term it is not (lam > 0)
    p_star = p.replace(E=y)
    descent = -np.asarray(dy.gail_field(z, p_star))[:, 1]
    assert_equal_up_to_a_constant(descent + one_step_descent(y, y, c, lam, alpha_p), 0.0)
    assert np.ptp(descent) > 0.1


def test_flow_as_run_is_stable_iff_alpha_at_most_lambda_and_contains_assumption_4_1():
  with jax.enable_x64(True):
    c, lam = 0.7, 0.5
    ks = np.array([0.0, 0.5, 3.0, 10.0, 30.0])
    alphas_p = np.linspace(-6.0, 1.5, 31)  # c lam = 0.35 lies between two grid points
    Es = np.geomspace(1e-3, 1.0, 25)
    k, alpha_p, E = np.meshgrid(ks, alphas_p, Es, indexing="ij")
    grid = dy.Params(c=c, lam=lam, k=k, alpha=alpha_p, E=E)
    np.testing.assert_allclose(dy.goal_residual(flow_as_run, grid), 0.0, atol=1e-12)
    stable = np.asarray(dy.max_real_eig_at_goal(flow_as_run, grid)).max(-1) < 0
    claimed = np.array([[gc.implemented_flow_stable(k, a / c, lam, c) for a in alphas_p]
                        for k in ks])
    np.testing.assert_array_equal(stable, claimed)
    assumption = np.array([[gc.assumption_4_1(k, a / c, lam, c) for a in alphas_p]
                           for k in ks])
    assert assumption.any() and np.all(claimed[assumption])
    assert (claimed & ~assumption).any()  # alpha = 0 with u2 on, for one


def test_assumption_check_and_warning():
  assert gc.assumption_4_1(1.0, -2.0, 0.5)          # (a), (b), (c) all hold
  assert gc.assumption_4_1_parts(10.0, -2.0, 0.5)["c"] is False  # dynamics.py's example
  assert not gc.assumption_4_1(0.0, -2.0, 0.5)      # k > 0
  assert gc.region_warning([(1.0, -2.0), (1.0, 0.0)], 0.5) is None  # alpha = 0: u2 off
  line = gc.region_warning([(1.0, -2.0), (1.0, -0.1), (10.0, 1.0)], 0.001)
  assert "\n" not in line
  assert "(k=1, alpha=-0.1: fails b)" in line and "k=1, alpha=-2" not in line
  assert "(k=10, alpha=1: fails a,b,c, unstable as run)" in line


# --- the expert density -----------------------------------------------------------------------

W, SIGMA = -0.3, 0.1  # the known expert: a ~ N(W s, SIGMA^2 I)


def test_estimated_log_density_matches_known_gaussian_expert():
  raw = PointMass()
  n = 32
  expert = lambda o, k: W * o + SIGMA * jax.random.normal(k, o.shape)
  out = jax.device_get(jax.jit(lambda k: evaluation.rollout_episodes(
      raw, expert, k, n, EPISODE))(jax.random.PRNGKey(0)))
  data = demos.ExpertData.from_trajectories(demos.Trajectories.from_episodes(
      [out["obs"][i, :EPISODE + 1] for i in range(n)], [out["action"][i] for i in range(n)],
      [out["reward"][i] for i in range(n)], [False] * n))
  bc = BC.create(BCConfig(policy_hidden=(16,)), 2)
  density, _ = gc.fit_expert_density(data, bc, jax.random.PRNGKey(1), 1000,
                                     BCHParams(learning_rate=1e-2))
  # fresh expert actions at the demo states
  obs = data.obs
  action = W * obs + SIGMA * jax.random.normal(jax.random.PRNGKey(2), obs.shape)
  true = networks.gaussian_log_prob(W * obs, jnp.full_like(obs, np.log(SIGMA)), action)
  est = density.log_prob(obs, action)
  assert float(jnp.mean(true - est)) < 0.05             # KL(expert || estimate), nats
  assert float(jnp.mean(jnp.abs(est - true))) < 0.15
  _, log_std = density.mean_log_std(obs)
  np.testing.assert_allclose(np.exp(log_std[0]), SIGMA, rtol=0.05)
  # the untrained network is far off: the fit is what makes the estimate
  untrained = density.replace(params=bc.policy.init(jax.random.PRNGKey(1), obs[:1]))
  assert float(jnp.mean(jnp.abs(untrained.log_prob(obs, action) - true))) > 1.0
  # smoothing adds the kernel's variance
  smooth = density.replace(smoothing_std=0.2)
  np.testing.assert_allclose(np.exp(2 * smooth.mean_log_std(obs)[1]),
                             np.exp(2 * log_std) + 0.04, rtol=1e-5)


# --- training ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def learners():
  raw = PointMass()
  expert = demos.load("pointmass").replace(meta={})
  ppo = PPO.create(PPOConfig(num_envs=16, unroll_length=10, num_unrolls=2, num_minibatches=4,
                             num_epochs=2, policy_hidden=(16, 16), value_hidden=(32, 32)),
                   envs.wrap_for_training(raw, EPISODE), raw.action_size)
  config = AdversarialConfig("gail", (32, 32), 2, 64)
  on = gc.GeneratorControlConfig(fit_steps=300)
  off = Adversarial.create(ppo, config, expert)
  u2 = Adversarial.create(ppo, dataclasses.replace(config, generator_control=on), expert)
  # init does not read generator_control: one program starts both learners
  init = jax.jit(jax.vmap(lambda k: off.init(k, 2, 2)))
  return expert, init, make_chunk(off.train_step, 5), make_chunk(u2.train_step, 5)


# alpha = 0 against D-only control: two programs compiled apart, so XLA may order a float sum
# differently in each (1e-9 to 3e-8 apart on the CPU without the fusion emitters); alpha = -0.1
# moves the same parameters by ~1e-2.
SAME_PROGRAM_ATOL = 1e-6


def test_alpha_zero_is_d_only_controlled_gail_and_alpha_acts(learners):
  expert, init, chunk_off, chunk_on = learners
  alphas = jnp.array([0.0, -0.1])
  hp = jax.vmap(lambda a: AdversarialHParams(
      PPOHParams(learning_rate=1e-3, entropy_cost=1e-3, discount=0.95), 1.0, 1e-3, a
  ).as_arrays())(alphas)
  keys = jnp.stack([jax.random.PRNGKey(0)] * 2)  # same seed: the runs differ in alpha only
  run_keys = jnp.stack([jax.random.PRNGKey(3)] * 2)
  off, _ = chunk_off(hp, init(keys), run_keys, expert)
  on, metrics = chunk_on(hp, init(keys), run_keys, expert)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a[0], b[0], rtol=0,
                                                       atol=SAME_PROGRAM_ATOL),
               (on.ppo.params, on.disc_params), (off.ppo.params, off.disc_params))
  assert not np.allclose(on.ppo.params["policy"]["params"]["log_std"][1],
                         off.ppo.params["policy"]["params"]["log_std"][1])
  for _ in range(2):  # 15 iterations in all
    run_keys = jax.vmap(lambda k: jax.random.split(k)[0])(run_keys)
    on, metrics = chunk_on(hp, on, run_keys, expert)
  # log pi - log E on the policy's samples, an estimate of KL(pi || E): u2 pulls it down
  kl = np.asarray(metrics["gen_control/log_ratio"])[:, -1]
  assert kl[1] < 0.7 * kl[0], kl
  assert np.all(np.asarray(metrics["gen_control/cost"])[0] == 0.0)


def test_generator_term_rides_per_minibatch_advantages():
  """With brax's per-minibatch advantages (rows are whole segments, so the term's per-sample
  data are regrouped with them) and tanh actions: alpha = 0 is still D-only
  control, and alpha < 0 still moves the policy."""
  raw = PointMass()
  expert = demos.load("pointmass").replace(meta={})
  ppo = PPO.create(PPOConfig(num_envs=8, unroll_length=10, num_unrolls=2, num_minibatches=4,
                             num_epochs=1, policy_hidden=(16, 16), value_hidden=(32, 32),
                             advantages_per_minibatch=True, action_squash="tanh"),
                   envs.wrap_for_training(raw, EPISODE), raw.action_size)
  config = AdversarialConfig("gail", (32, 32), 2, 64)
  on = gc.GeneratorControlConfig(fit_steps=50)
  ends = []
  off = Adversarial.create(ppo, config, expert)
  # init reads no generator_control: both learners start from this one state
  start = jax.jit(lambda k: off.init(k, 2, 2))(jax.random.PRNGKey(0))
  # alpha is traced: the controlled program is compiled once and run at 0 and -0.1.
  for adv, alphas in ((off, (0.0,)),
                      (Adversarial.create(ppo, dataclasses.replace(config, generator_control=on),
                                          expert), (0.0, -0.1))):
    step = jax.jit(lambda h, s, k: adv.train_step(h, s, k, expert))
    for alpha in alphas:
      hp = AdversarialHParams(PPOHParams(learning_rate=1e-3), 1.0, 1e-3, alpha).as_arrays()
      state, _ = step(hp, start, jax.random.PRNGKey(1))
      ends.append(jax.tree.leaves(state.ppo.params))
  for a, b in zip(ends[0], ends[1]):
    np.testing.assert_allclose(a, b, rtol=0, atol=SAME_PROGRAM_ATOL)
  assert all(np.all(np.isfinite(x)) for x in ends[2])
  assert max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(ends[1], ends[2])) > 1e-3


# --- run.py -----------------------------------------------------------------------------------

def run_guarded(capsys, **kwargs):
  code = cli.guarded(lambda: runner.run(RunConfig(**kwargs)))
  return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("kwargs, message", [
    (dict(alpha="-1,x"), "--alpha '-1,x': expected numbers separated by commas"),
    (dict(alpha="nan"), "--alpha nan: expected finite numbers"),
    (dict(algo="gail", k="0", alpha="-1"), "runs with --algo cgail only"),
    (dict(algo="airl", alpha="-1"), "runs with --algo cgail only"),
    (dict(alpha="-1", density_steps=0), "--density-steps must be >= 1"),
])
def test_bad_alpha_values_exit_2_with_one_line(capsys, tmp_path, kwargs, message):
  code, err = run_guarded(capsys, out=tmp_path / "run", **kwargs)
  assert code == 2 and err[-1].startswith("error: ") and message in err[-1], err
  assert not (tmp_path / "run").exists()


def test_run_py_sweeps_alpha_with_k_and_warns_outside_assumption_4_1(capsys, tmp_path):
  code, err = run_guarded(capsys, env="pointmass", algo="cgail", k="1", alpha="0,-0.1",
                          num_envs=16, eval_episodes=4, chunks=1, total_steps=320,
                          density_steps=50, out=tmp_path / "run")
  assert code == 0
  warnings = [line for line in err if line.startswith("warning: ")]
  assert len(warnings) == 1 and "(k=1, alpha=-0.1: fails b)" in warnings[0], err
  runs = json.loads((tmp_path / "run" / "eval.json").read_text())["runs"]
  assert [(r["k"], r["alpha"], r["seed"]) for r in runs] == [(1.0, 0.0, 0), (1.0, -0.1, 0)]
  header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0]
  assert "eval/return[k=1,alpha=-0.1,seed=0]" in header


def test_clipped_term_stops_pulling_outside_the_trust_region_like_ppo():
  eps = 0.2
  log_old = jnp.zeros(6)
  # rho = 2 (above 1 + eps) and 0.5 (below 1 - eps), each with a cost above and below the mean
  log_rho = jnp.log(jnp.array([2.0, 2.0, 0.5, 0.5, 1.0, 1.0]))
  log_expert = jnp.array([3.0, -3.0, -5.0, 3.0, -3.0, 3.0])
  args = (log_expert, jnp.float32(-0.5), jnp.float32(0.1), 5.0)
  grad = lambda clip: np.asarray(jax.grad(lambda l: gc.control_loss(
      l, log_old, *args, clip_eps=clip)[0])(log_rho))
  cost = np.asarray(gc.control_cost(log_rho, log_expert, *args[1:]))
  centred = cost - cost.mean()
  free, clipped = grad(None), grad(eps)
  np.testing.assert_allclose(free, np.exp(np.asarray(log_rho)) * centred / 6, rtol=1e-5)
  # PPO's rule with advantage -c: no gradient where rho has left [1 - eps, 1 + eps] in the
  # direction the term pulls (up for c < 0, down for c > 0), the full one elsewhere
  up = (np.asarray(log_rho) > np.log(1 + eps)) & (centred < 0)
  down = (np.asarray(log_rho) < np.log(1 - eps)) & (centred > 0)
  assert up.any() and down.any()  # both cases present
  pulled_out = up | down
  np.testing.assert_array_equal(clipped[pulled_out], 0.0)
  np.testing.assert_allclose(clipped[~pulled_out], free[~pulled_out], rtol=1e-6)
  # at rho = 1 (the first minibatch) clipped and unclipped agree: value and gradient
  at_one = lambda clip: jax.value_and_grad(lambda l: gc.control_loss(
      l, log_old, *args, clip_eps=clip)[0])(log_old)
  (v0, g0), (v1, g1) = at_one(None), at_one(eps)
  np.testing.assert_allclose(v1, v0, rtol=1e-6)
  np.testing.assert_allclose(g1, g0, rtol=1e-6)
