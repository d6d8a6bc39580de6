"""Actor and critic networks over the 19-number observation, with running normalisation."""

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.modules.distributions import IndependentNormal

from agile_rl.objectives.symmetry import (MIRROR_ACTION_SIGNS,
                                         MIRROR_OBSERVATION_SIGNS,
                                         MIRROR_PRIVILEGED_SIGNS)
from agile_rl.transforms.observation import OBSERVATION_SIZE

ACTION_SIZE = 4
DISTRIBUTIONS = ("tanh_normal", "normal")
OBSERVATION_SCALES = ("running", "fixed")
HIDDEN_DTYPES = ("float32", "bfloat16")


# Physical scales of the observation over the task's flights (OBSERVATION_LAYOUT
# order), close to what a full-range run's running statistics settle at:
# positions about the start-to-target corridor [m], quaternion about level,
# velocities [m/s], body rates [rad/s]. The gate moves in y and z only.
FIXED_OBSERVATION_MEAN = (1.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                          0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
FIXED_OBSERVATION_STD = (2.0, 1.0, 1.0, 0.2, 0.2, 0.2, 0.2, 2.0, 1.0, 1.0,
                         2.0, 1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 2.0, 2.0)


class RunningNorm(nn.Module):
  """Normalises inputs by running mean and variance, clipped to +-`clip`.

  The statistics are buffers updated in place (`update`), so every module
  that holds them, a loss included, sees the same values. `freeze` fixes
  them (e.g. to FIXED_OBSERVATION_MEAN and _STD): `update` then does nothing.
  """

  def __init__(self, size, clip=5.0, eps=1e-6):
    super().__init__()
    self.clip = float(clip)
    self.eps = float(eps)
    self.frozen = False
    self.register_buffer("mean", torch.zeros(size))
    self.register_buffer("var", torch.ones(size))
    self.register_buffer("count", torch.tensor(0.0))

  @torch.no_grad()
  def freeze(self, mean, std):
    """Fixes the statistics to `mean` and `std` (each of length size)."""
    self.mean.copy_(torch.as_tensor(mean, dtype=self.mean.dtype))
    self.var.copy_(torch.as_tensor(std, dtype=self.var.dtype) ** 2)
    self.frozen = True

  @torch.no_grad()
  def update(self, x):
    """Adds a batch (..., size) to the statistics (Chan et al.'s parallel
    update); nothing once frozen."""
    if self.frozen:
      return
    x = x.reshape(-1, x.shape[-1]).to(self.mean.dtype)
    n = x.shape[0]
    if n == 0:
      return
    batch_mean = x.mean(0)
    batch_var = x.var(0, unbiased=False)
    total = self.count + n
    delta = batch_mean - self.mean
    m2 = self.var * self.count + batch_var * n + delta ** 2 * self.count * n / total
    self.mean.add_(delta * n / total)
    self.var.copy_(m2 / total)
    self.count.copy_(total)

  def forward(self, x):
    normalised = (x - self.mean) / torch.sqrt(self.var + self.eps)
    return normalised.clamp(-self.clip, self.clip)

  def denormalize(self, x):
    """The inverse map, unclipped: mean + std · x."""
    return self.mean + torch.sqrt(self.var + self.eps) * x


def run_mlp(mlp, x, hidden_dtype="float32"):
  """`mlp`(x) in float32, or with its hidden layers in bfloat16 (CPU
  autocast: faster matrix products on CPUs with AMX or AVX512-BF16) and its
  output layer in float32 on float32 features, so that actions and values
  are not rounded to bfloat16's 8 bits. Each row's result does not depend on
  the batch it is computed in (tests/test_ppo.py)."""
  if hidden_dtype == "float32":
    return mlp(x)
  *hidden, output = mlp
  with torch.autocast("cpu", dtype=torch.bfloat16):
    for layer in hidden:
      x = layer(x)
  return output(x.float())


def _with_mirror(x, signs):
  """x and its mirror image stacked along a new first dimension."""
  return torch.stack([x, x * signs.to(x.dtype)])


class GaussianHead(nn.Module):
  """MLP to the mean of the action distribution; a learned, state-independent
  log standard deviation gives the scale.

  ``mirror_symmetric``: the mean is the average of the MLP's action and the
  mirror image of its action for the mirrored observation (`symmetry`), so
  the policy is exactly equivariant, pi(M o) = M pi(o): a flight mirrored in
  y is flown mirrored, and a drone on the gate's axis before a still ring
  gets no sideways command of the network's own. ``std_min``: a floor under
  the scale (0: none); an attribute, which the trainer lowers between
  iterations with `PPOConfig.action_std_min_until_level`."""

  def __init__(self, norm, hidden, activation, initial_log_std, mirror_symmetric=False,
               hidden_dtype="float32", std_min=0.0):
    super().__init__()
    self.norm = norm
    self.std_min = float(std_min)
    self.mirror_symmetric = mirror_symmetric
    self.hidden_dtype = hidden_dtype
    # not in the state dict: constants, and older checkpoints load as they are
    self.register_buffer("observation_signs", torch.tensor(MIRROR_OBSERVATION_SIGNS),
                         persistent=False)
    self.register_buffer("action_signs", torch.tensor(MIRROR_ACTION_SIGNS),
                         persistent=False)
    self.mlp = MLP(in_features=OBSERVATION_SIZE, out_features=ACTION_SIZE,
                   num_cells=list(hidden), activation_class=activation)
    self.log_std = nn.Parameter(torch.full((ACTION_SIZE,), float(initial_log_std)))
    # A small last layer: the first policy acts near the mean action (hover-ish).
    last = self.mlp[-1]
    nn.init.uniform_(last.weight, -1e-3, 1e-3)
    nn.init.zeros_(last.bias)

  def forward(self, observation):
    if self.mirror_symmetric:
      loc, mirrored = run_mlp(self.mlp, self.norm(_with_mirror(
          observation, self.observation_signs)), self.hidden_dtype)
      loc = 0.5 * (loc + mirrored * self.action_signs.to(loc.dtype))
    else:
      loc = run_mlp(self.mlp, self.norm(observation), self.hidden_dtype)
    return loc, self.std().expand_as(loc)

  def std(self):
    """The standard deviation of each of the 4 actions (pre-tanh action
    units, dimensionless), the floor ``std_min`` included."""
    std = self.log_std.exp()
    if self.std_min:  # a floor: no gradient pushes the std below it
      std = std.clamp(min=self.std_min)
    return std


class CriticBody(nn.Module):
  """MLP to the state value. With a `value_norm` (rl-games' normalize_value)
  the MLP outputs the value in units of the running statistics of the value
  targets, V = mean + std · mlp(x): the returns (hundreds here) are then
  of order 1 at the last layer, where Adam's steps of ~lr would otherwise
  take thousands of steps to reach them. ``mirror_symmetric``: the value is
  the average over the state and its mirror image, V(M s) = V(s)."""

  def __init__(self, norm, hidden, activation, extra_features=0, value_norm=None,
               mirror_symmetric=False, hidden_dtype="float32"):
    super().__init__()
    self.norm = norm
    self.value_norm = value_norm
    self.mirror_symmetric = mirror_symmetric
    self.hidden_dtype = hidden_dtype
    signs = MIRROR_OBSERVATION_SIGNS + MIRROR_PRIVILEGED_SIGNS[:extra_features]
    self.register_buffer("feature_signs", torch.tensor(signs), persistent=False)
    self.mlp = MLP(in_features=OBSERVATION_SIZE + extra_features, out_features=1,
                   num_cells=list(hidden), activation_class=activation)

  def forward(self, observation, *privileged):
    state = torch.cat([observation] + [x.to(observation.dtype) for x in privileged], dim=-1)
    if self.mirror_symmetric:
      state = _with_mirror(state, self.feature_signs)
    observation, privileged = state.split(
        [OBSERVATION_SIZE, state.shape[-1] - OBSERVATION_SIZE], dim=-1)
    # the privileged inputs are of order 1 already: not normalised
    value = run_mlp(self.mlp, torch.cat([self.norm(observation), privileged], dim=-1),
                    self.hidden_dtype)
    if self.mirror_symmetric:
      value = value.mean(0)
    if self.value_norm is not None:
      value = self.value_norm.denormalize(value)
    return value


PRIVILEGED_KEYS = (("gate_bonus", "paid"), ("gate", "angle"),
                   ("gate", "angular_velocity"))
"""What a privileged critic sees beside the observation: whether this
episode's gate bonus is paid (0/1; the return ahead differs by the bonus
between two nearby states at the ring), the gate's hinge angle [rad] and rate
[rad/s] (the swing's phase, which the observation holds only implicitly)."""


def make_actor_critic(actor_hidden=(256, 256, 128), critic_hidden=(256, 256, 128),
                      activation=nn.ELU, distribution="tanh_normal",
                      initial_log_std=-0.5, privileged_critic=False,
                      observation_scales="running", normalize_value=False,
                      mirror_symmetric=False, hidden_dtype="float32",
                      action_std_min=0.0):
  """(actor, critic, observation norm).

  The actor maps ``"observation"`` to ``"action"`` in [-1, 1]^4 and its
  ``"action_log_prob"``; the critic maps it to ``"state_value"``. Both share
  one `RunningNorm`. ``distribution``: "tanh_normal" (squashed: actions stay in
  bounds and log-probabilities are those of the actions taken) or "normal"
  (rl-games style: the env clips the action; log-probabilities are of the
  unclipped sample). ``privileged_critic``: the critic also reads
  `PRIVILEGED_KEYS` (an asymmetric actor-critic, beyond the thesis; the actor
  never sees them, so the policy runs on the observation alone).
  ``observation_scales``: "running" (the norm's statistics follow the data,
  as rl-games' normalize_input) or "fixed" (FIXED_OBSERVATION_MEAN and _STD,
  frozen: a curriculum's first levels, with a still gate, would otherwise
  set the statistics of the gate's velocity near 0 and clip it later). Either
  way the statistics are buffers of the actor's state, so a saved policy
  loads without knowing which. ``normalize_value``: the critic outputs its
  value through a `RunningNorm` of the value targets (``critic.module.value_norm``,
  updated by the trainer; see `CriticBody`); ``"state_value"`` stays in
  reward units either way. ``mirror_symmetric``: the actor equivariant and
  the critic invariant under the task's y -> -y mirror (`symmetry`; beyond
  the thesis), by averaging each network over a state and its mirror image.
  ``hidden_dtype``: "float32", or "bfloat16" for the hidden layers of both
  networks (`run_mlp`); normalisation and output layers stay float32.
  ``action_std_min``: a floor under the Gaussian's scale (before the tanh;
  0: none), beyond the thesis.
  """
  if distribution not in DISTRIBUTIONS:
    raise ValueError(f"distribution={distribution!r}; allowed values: "
                     f"{', '.join(map(repr, DISTRIBUTIONS))}")
  if hidden_dtype not in HIDDEN_DTYPES:
    raise ValueError(f"hidden_dtype={hidden_dtype!r}; allowed values: "
                     f"{', '.join(map(repr, HIDDEN_DTYPES))}")
  if observation_scales not in OBSERVATION_SCALES:
    raise ValueError(f"observation_scales={observation_scales!r}; allowed values: "
                     f"{', '.join(map(repr, OBSERVATION_SCALES))}")
  norm = RunningNorm(OBSERVATION_SIZE)
  if observation_scales == "fixed":
    norm.freeze(FIXED_OBSERVATION_MEAN, FIXED_OBSERVATION_STD)
  head = TensorDictModule(GaussianHead(norm, actor_hidden, activation,
                                       initial_log_std, mirror_symmetric, hidden_dtype,
                                       action_std_min),
                          in_keys=["observation"], out_keys=["loc", "scale"])
  if distribution == "tanh_normal":
    dist_class, dist_kwargs = TanhNormal, {"low": -1.0, "high": 1.0}
  else:
    dist_class, dist_kwargs = IndependentNormal, {}
  actor = ProbabilisticActor(
      head, in_keys=["loc", "scale"], out_keys=["action"],
      distribution_class=dist_class, distribution_kwargs=dist_kwargs,
      return_log_prob=True)
  extra = PRIVILEGED_KEYS if privileged_critic else ()
  value_norm = RunningNorm(1, clip=float("inf")) if normalize_value else None
  critic = ValueOperator(CriticBody(norm, critic_hidden, activation, len(extra),
                                    value_norm, mirror_symmetric, hidden_dtype),
                         in_keys=["observation", *extra])
  return actor, critic, norm
