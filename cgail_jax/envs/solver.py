"""MJX solver settings per task: brax's, and the faster ones this project measured.

brax ships MJX Ant with Newton at iterations 1 / ls_iterations 4 but leaves HalfCheetah,
Hopper and Walker2d on their XML settings (Newton, iterations 4, ls_iterations 50), which is
why they step 6-10x slower on a GPU. ``TUNED`` is chosen by
``benchmarks/solver_settings.py``: the fastest setting whose 1000-step random-action
rollout of 4096 envs stays finite and whose mean |qpos - qpos(brax)| over the first 50
steps is at most 0.01 (the measurements: docs/history.md).
"""

from __future__ import annotations

import dataclasses

import mujoco

_SOLVERS = {
    "newton": mujoco.mjtSolver.mjSOL_NEWTON,
    "cg": mujoco.mjtSolver.mjSOL_CG,
}


@dataclasses.dataclass(frozen=True)
class SolverSettings:
  """The MJX options this project varies. Static: they shape the compiled program."""

  solver: str = "newton"
  iterations: int = 4
  ls_iterations: int = 50

  def __post_init__(self):
    if self.solver not in _SOLVERS:
      raise ValueError(f"unknown solver {self.solver!r}; valid: {', '.join(_SOLVERS)}")
    if self.iterations < 1 or self.ls_iterations < 1:
      raise ValueError("iterations and ls_iterations must be >= 1")

  def label(self) -> str:
    return f"{self.solver}-it{self.iterations}-ls{self.ls_iterations}"

  def as_dict(self) -> dict:
    return dataclasses.asdict(self)


# What brax ships with backend="mjx" (ant.py sets Ant's; the others keep their XML's).
BRAX = {
    "ant": SolverSettings("newton", 1, 4),
    "halfcheetah": SolverSettings("newton", 4, 50),
    "hopper": SolverSettings("newton", 4, 50),
    "swimmer": SolverSettings("newton", 8, 50),
    "walker2d": SolverSettings("newton", 4, 50),
}

# The fastest setting within the drift limit per task; 3 iterations drift past it on
# Walker2d and HalfCheetah. Speed-ups, drifts, and the settings older experts used:
# docs/history.md.
TUNED = {
    "ant": BRAX["ant"],
    "halfcheetah": SolverSettings("newton", 4, 4),
    "hopper": SolverSettings("newton", 2, 4),
    "swimmer": SolverSettings("newton", 1, 4),
    "walker2d": SolverSettings("newton", 4, 4),
}


def resolve(task: str, settings: "str | SolverSettings") -> SolverSettings | None:
  """Turns ``"tuned"``, ``"brax"`` or explicit settings into ``SolverSettings``
  (None for a task that is not simulated by MJX)."""
  if task not in BRAX:
    return None
  if isinstance(settings, SolverSettings):
    return settings
  table = {"tuned": TUNED, "brax": BRAX}.get(settings)
  if table is None:
    raise ValueError(f"unknown solver settings {settings!r}; valid: tuned, brax")
  return table[task]


def apply(sys, settings: SolverSettings):
  """Returns brax ``System`` ``sys`` with ``settings`` in its MuJoCo options."""
  return sys.tree_replace({
      "opt.solver": _SOLVERS[settings.solver],
      "opt.iterations": settings.iterations,
      "opt.ls_iterations": settings.ls_iterations,
  })
