"""benchmarks/bc_warm_start_seeds.py without a clone: its TF32 rounding of matmul inputs
(on only inside the context, and only for floats), and user errors as one line."""

import jax
import jax.numpy as jnp
import numpy as np
import bc_warm_start_seeds as probe  # benchmarks/ is on pytest's pythonpath (pyproject)

from cgail_jax.host import cli


def test_tf32_rounds_matmul_inputs_to_ten_mantissa_bits_inside_the_context_only():
  a = jnp.asarray([[1.0 + 2.0 ** -12]])  # below TF32's 10-bit mantissa, within float32's
  b = jnp.asarray([[1.0]])
  dims = (((1,), (0,)), ((), ()))
  # flax's Dense calls jax.lax.dot_general when it runs, which is what the context swaps
  dense = lambda x, y: jax.lax.dot_general(x, y, dims)
  with probe.tf32_matmuls(True):
    rounded = float(jax.jit(dense)(a, b)[0, 0])
    ints = np.asarray(jax.lax.dot_general(jnp.asarray([[3]]), jnp.asarray([[5]]), dims))
  assert rounded == 1.0
  assert ints.tolist() == [[15]]  # integer operands left as they are
  after = lambda x, y: jax.lax.dot_general(x, y, dims)  # a new function: traced afresh
  assert float(jax.jit(after)(a, b)[0, 0]) == 1.0 + 2.0 ** -12
  with probe.tf32_matmuls(False):
    assert float(dense(a, b)[0, 0]) == 1.0 + 2.0 ** -12


def test_a_task_without_a_warm_start_or_no_seeds_is_one_line(capsys):
  assert cli.guarded(lambda: probe.main(probe.Args(env="hopper"))) == 2
  err = capsys.readouterr().err
  assert err.count("\n") == 1 and "--env 'hopper': expected a task whose recipe" in err
  assert "halfcheetah" in err
  assert cli.guarded(lambda: probe.main(probe.Args(env="halfcheetah", seeds=0))) == 2
  assert "--seeds must be >= 1, got 0" in capsys.readouterr().err
