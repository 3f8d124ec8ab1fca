"""An MJX swimmer with brax's observation, action, reward and episode definition.

brax's ``Swimmer`` refuses ``backend="mjx"`` (it predates MJX's fluid model), but MJX
supports the inertia-box viscosity that ``swimmer.xml`` uses (``<option viscosity=...>``).
This class keeps brax's reset, step, reward and observation code by inheritance and only
builds the pipeline on MJX, so the two definitions cannot drift apart.
"""

from brax.envs import swimmer as brax_swimmer
from brax.envs.base import PipelineEnv
from brax.io import mjcf
from etils import epath

# brax's own default (swimmer.py): 4 physics steps of 0.01 s per environment step.
N_FRAMES = 4


class MJXSwimmer(brax_swimmer.Swimmer):
  """brax's Swimmer on the MJX pipeline.

  Observation float32 [8]: joint angles without the (x, y) slider positions, then all
  five joint velocities. Action float32 [2] in [-1, 1]. Reward: forward x velocity of
  the tip minus 1e-4 * |action|^2. No termination; episodes end by time limit only.
  """

  def __init__(
      self,
      forward_reward_weight: float = 1.0,
      ctrl_cost_weight: float = 1e-4,
      reset_noise_scale: float = 0.1,
      exclude_current_positions_from_observation: bool = True,
      n_frames: int = N_FRAMES,
  ):
    path = epath.resource_path("brax") / "envs/assets/swimmer.xml"
    sys = mjcf.load(path)
    # Skip brax_swimmer.Swimmer.__init__ (it rejects MJX); set the same fields it sets.
    PipelineEnv.__init__(self, sys=sys, backend="mjx", n_frames=n_frames)
    self._forward_reward_weight = forward_reward_weight
    self._ctrl_cost_weight = ctrl_cost_weight
    self._reset_noise_scale = reset_noise_scale
    self._exclude_current_positions_from_observation = (
        exclude_current_positions_from_observation
    )
