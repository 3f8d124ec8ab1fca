"""K independent batched Cholesky factorisations in one jitted function, on the CPU.

    python cholesky_hang_repro.py N BATCH K      # N x N matrices, BATCH of them, K calls

On this project's 2-core CPU with jaxlib 0.10.2, `9 1280 2` and `9 1280 4` hung (0% CPU);
`9 1280 1`, `9 256 4` and `taskset -c 0 python cholesky_hang_repro.py 9 1280 4` finished.
"""
import sys
import time

import jax
import jax.numpy as jnp

n, batch, calls = (int(a) for a in sys.argv[1:4])


def factor_all(a):
  total = 0.0
  for i in range(calls):
    m = a[i] @ jnp.swapaxes(a[i], -1, -2) + jnp.eye(n)
    total += jax.scipy.linalg.cho_factor(m)[0].sum()
  return total


a = jax.random.normal(jax.random.key(0), (calls, batch, n, n))
f = jax.jit(factor_all)
t = time.time()
for _ in range(20):
  f(a).block_until_ready()
print("finished", n, batch, calls, f"{time.time() - t:.2f} s", flush=True)
