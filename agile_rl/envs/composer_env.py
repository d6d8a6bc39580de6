"""TorchRL env over the composer `Environment` of the swinging-gate task.

One simulation, one Python `Environment.step` per control step: the reference
implementation, and the one to render or view. torchrl's `DMControlWrapper`
refuses composer environments and seeds through ``task._random``, which
composer tasks lack; this wrapper seeds composer's own random state, the one
the task's start-state sampling draws from.
"""

import torch
from tensordict import TensorDict
from torchrl.envs import EnvBase

from agile_rl.envs.raw_keys import (CONTACT_SENSOR, RAW_KEYS, UNITS,
                                    make_specs, rotor_thrusts)
from agile_rl.envs.task import make_composer_env


class ComposerGateEnv(EnvBase):
  """The composer swinging-gate environment as a TorchRL env (batch size []).

  Args:
    env: a composer `Environment` of `SwingingGateTask`, or None to make one
      with `make_composer_env(ranges, training=training, **task_kwargs)`.
    ranges, training, **task_kwargs: for the environment made when env is None.
    seed: seed of composer's random state; None leaves it as it is.
    dtype: dtype of the raw keys and the action.

  Keys: the raw keys of `agile_rl.envs.raw_keys.RAW_KEYS` (units in
  ``raw_key_units``), ``"reward"`` (always 0; reward terms are transforms),
  ``"done"``, ``"terminated"`` (a crash, or a diverged simulation) and
  ``"truncated"`` (700 steps). Action: the four rotor thrusts [N], clipped to
  [0, 0.15].
  """

  raw_key_units = UNITS

  def __init__(self, env=None, *, ranges="train", training=True, seed=None,
               dtype=torch.float32, device="cpu", **task_kwargs):
    if env is None:
      env = make_composer_env(ranges, training=training, **task_kwargs)
    super().__init__(device=device, batch_size=torch.Size([]))
    self._env = env
    self._dtype = dtype
    (self.observation_spec, self.action_spec, self.reward_spec,
     self.done_spec) = make_specs(self.batch_size, dtype)
    self._observation_names = {key: name for key, (name, _, _)
                               in RAW_KEYS.items()}
    if seed is not None:
      self.set_seed(seed)

  @property
  def composer_env(self):
    """The wrapped composer `Environment`."""
    return self._env

  @property
  def physics(self):
    return self._env.physics

  @property
  def task(self):
    return self._env.task

  def _observation(self, observation):
    td = TensorDict({}, batch_size=self.batch_size, device=self.device)
    for key, name in self._observation_names.items():
      td.set(key, torch.as_tensor(observation[name], dtype=self._dtype,
                                  device=self.device))
    return td

  def _flags(self, td, terminated, truncated):
    terminated = torch.tensor([terminated], device=self.device)
    truncated = torch.tensor([truncated], device=self.device)
    td.set("terminated", terminated)
    td.set("truncated", truncated)
    td.set("done", terminated | truncated)
    return td

  def _reset(self, tensordict=None, **kwargs):
    timestep = self._env.reset()
    td = self._observation(timestep.observation)
    return self._flags(td, False, False)

  def _step(self, tensordict):
    thrust = rotor_thrusts(tensordict.get("action"), self.batch_size)
    timestep = self._env.step(thrust)
    td = self._observation(timestep.observation)
    td.set("reward", torch.zeros(1, dtype=self._dtype, device=self.device))
    last = timestep.last()
    # Composer ends a diverged simulation with discount 0, like a crash.
    terminated = last and timestep.discount == 0.0
    return self._flags(td, terminated, last and not terminated)

  def _set_seed(self, seed):
    self._env.random_state.seed(seed)
    # A new seed starts a new run: the two-stage scheme draws a new gate angle.
    self._env.task.reset_kept_gate_angle()

  def gate_contacts(self):
    """Number of drone-gate contacts in the current state."""
    return int(self._env.physics.named.data.sensordata[CONTACT_SENSOR][0])

  def close(self, *, raise_if_closed=True):
    if self._env is not None:
      self._env.close()
      self._env = None
    super().close(raise_if_closed=raise_if_closed)
