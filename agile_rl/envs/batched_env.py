"""TorchRL env stepping many swinging-gate simulations at once on `mujoco.batch`.

The model is the one `SwingingGateTask` compiles (same MJCF, same sensors);
start states come from the task's `draw_start_states` with one random state per
simulation, and termination from `termination.crash_mask`: one definition of
the task, stepped on MuJoCo's C thread pool instead of a Python loop.
"""

import os

import mujoco
import mujoco.batch
import numpy as np
import torch
from dm_control import mjcf
from tensordict import TensorDict
from torchrl.envs import EnvBase

from agile_rl.envs import termination
from agile_rl.envs.initial_state import draw_start_states, start_ranges
from agile_rl.envs.crazyflie import MAX_ROTOR_THRUST
from agile_rl.envs.raw_keys import (CONTACT_SENSOR, RAW_KEYS, UNITS,
                                    checked_action, make_specs, rotor_thrusts)
from agile_rl.envs.task import SwingingGateTask

_VEL = mujoco.mjtStage.mjSTAGE_VEL
_NONE = mujoco.mjtStage.mjSTAGE_NONE
# Warnings that mean MuJoCo found the state non-finite or huge and reset it.
_DIVERGENCE_WARNINGS = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                        mujoco.mjtWarning.mjWARN_BADQVEL,
                        mujoco.mjtWarning.mjWARN_BADQACC)]
_LEVEL_QUATERNION = np.array([1.0, 0.0, 0.0, 0.0])


def check_positive_int(name, value):
  if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
      or value <= 0:
    raise ValueError(f"{name}={value!r}; allowed values: integers >= 1")
  return int(value)


class BatchedGateEnv(EnvBase):
  """`num_envs` swinging-gate simulations as one TorchRL env, batch size [num_envs].

  Args:
    num_envs: number of simulations (>= 1).
    ranges: start ranges, "train" or "test".
    training: the two-stage start scheme (each simulation keeps its gate angle
      across resets) if True; both redrawn each episode if False.
    nthread: threads of MuJoCo's pool (>= 1); None: all CPUs.
    seed: seed of the simulations' start states; None: fresh entropy.
    dtype: dtype of the raw keys and the action (the physics runs in float64).
    rate_law: None, or an `agile_rl.transforms.ctbr.RateLaw` to run at every
      physics substep on that substep's gyro reading; the action is then
      (c [m/s^2] in [0, c_max], body-rate setpoints [rad/s] in
      [-omega_max, omega_max]) instead of the four rotor thrusts [N].
    staggered_start: if True, the episode after a simulation's first
      truncation (700 steps survived) starts its 700-step clock at a random
      step in [0, 700), so that it is truncated sooner. Episodes then end at
      spread-out times instead of in waves: without it, drones whose episodes
      began together (at the first reset, or after a wave of crashes of an
      early policy) and no longer crash truncate together for the rest of a
      run, and a 32-step batch holds the same phase of every episode (all
      approaching the gate, or all hovering), for 22 iterations in turn. A
      full reset makes every simulation's next first truncation count again.
      The clock is not observed.
    **task_kwargs: `physics_timestep`, `integrator` of `SwingingGateTask`.

  Keys as `ComposerGateEnv`'s. Partial resets follow ``"_reset"``. A
  simulation that diverges (MuJoCo flags a bad position, velocity or
  acceleration, or a reading turns non-finite) is reset to a finite state and
  reported as terminated (a crash) in that step; the others go on.
  """

  raw_key_units = UNITS

  def __init__(self, num_envs, *, ranges="train", training=True, nthread=None,
               seed=None, dtype=torch.float32, device="cpu", rate_law=None,
               staggered_start=False, **task_kwargs):
    num_envs = check_positive_int("num_envs", num_envs)
    if nthread is not None:
      nthread = check_positive_int("nthread", nthread)
    task = SwingingGateTask(ranges=ranges, training=training, **task_kwargs)
    super().__init__(device=device, batch_size=torch.Size([num_envs]))
    self._dtype = dtype
    self._rate_law = rate_law
    self._staggered_start = bool(staggered_start)
    self._clock_staggered = np.zeros(num_envs, dtype=bool)
    if rate_law is None:
      self._action_low, self._action_high = 0.0, MAX_ROTOR_THRUST
    else:
      omega_max = rate_law.omega_max.numpy()
      self._action_low = np.concatenate([[0.0], -omega_max])
      self._action_high = np.concatenate([[rate_law.c_max], omega_max])
    (self.observation_spec, self.action_spec, self.reward_spec,
     self.done_spec) = make_specs(self.batch_size, dtype, self._action_low,
                                  self._action_high)

    self.task = task
    # The physics owns the compiled model; keep it alive with the batch.
    self._physics = mjcf.Physics.from_mjcf_model(task.root_entity.mjcf_model)
    model = self._physics.model.ptr
    # persistent: one MjData per simulation, so each control step continues
    # from the position/velocity stage the previous one computed for its
    # sensors instead of computing it again (~18 % faster here).
    self._batch = mujoco.batch.Batch(model, num_envs,
                                     nthread=nthread or os.cpu_count() or 1,
                                     persistent=True)
    self._n_substeps = task.physics_steps_per_control_step
    drone = self._physics.bind(task.drone_joint)
    hinge = self._physics.bind(task.gate.hinge)
    self._drone_qpos = int(drone.qposadr)
    self._collision_geom = int(self._physics.bind(task.drone.collision_geom).element_id)
    self._gate_solid_fraction = 1.0
    self._hinge_qpos = int(hinge.qposadr)
    self._sensor_columns = {
        key: slice(model.sensor(name).adr[0], model.sensor(name).adr[0] + size)
        for key, (name, size, _) in RAW_KEYS.items()}
    self._contact_column = int(model.sensor(CONTACT_SENSOR).adr[0])

    self._batch.reset([0], stage=_NONE)
    self._default_state = self._batch.state[0].copy()
    self._state = self._batch.state
    self._qpos = self._batch.bind("qpos")
    self._ctrl = self._batch.bind("ctrl")
    self._sensordata = self._batch.bind("sensordata")
    self._step_count = np.zeros(num_envs, dtype=np.int64)
    self._kept_gate_angle = np.full(num_envs, np.nan)
    self._narrow_ranges, self._narrow_count = None, 0  # set_ranges
    self._resumed_clocks = None  # (clocks, staggered) for the next full reset
    self._warning_count = self._divergence_warnings()
    self._set_seed(seed)

  # --- properties ----------------------------------------------------------

  @property
  def num_envs(self):
    return self.batch_size[0]

  @property
  def batch(self):
    """The underlying `mujoco.batch.Batch`."""
    return self._batch

  @property
  def model(self):
    """The compiled `mujoco.MjModel` (the composer task's)."""
    return self._physics.model.ptr

  @property
  def qpos(self):
    """Live view (num_envs, nq) of the joint positions: the drone's free joint
    (position [m], quaternion w x y z, world frame) and the hinge angle [rad].
    Read it to render a simulation; write states with `set_start_states`."""
    return self._qpos

  @property
  def nthread(self):
    return self._batch.nthread

  @property
  def step_count(self):
    """Control steps since each simulation's last reset, (num_envs,)."""
    return self._step_count.copy()

  # --- seeding and start states -----------------------------------------------

  def _set_seed(self, seed):
    # One RandomState per simulation: simulation i of a batch seeded s draws
    # exactly what a composer env seeded simulation_seeds[i] draws.
    self.simulation_seeds = np.random.SeedSequence(seed).generate_state(
        self.num_envs)
    self._random_states = [np.random.RandomState(int(s))
                           for s in self.simulation_seeds]
    self._kept_gate_angle[:] = np.nan
    self._clock_random = np.random.default_rng(self.simulation_seeds)

  def _draw_start_states(self, ids):
    keep = self.task.training
    ids = np.asarray(ids)
    positions, angles = np.empty((len(ids), 3)), np.empty(len(ids))
    # the first narrow_share of the simulations draw from the narrow ranges;
    # each simulation's own random state draws the same uniforms either way
    narrow = ids < self._narrow_count
    for part, ranges in ((~narrow, self.task.ranges), (narrow, self._narrow_ranges)):
      if part.any():
        positions[part], angles[part] = draw_start_states(
            [self._random_states[i] for i in ids[part]], ranges,
            self._kept_gate_angle[ids[part]] if keep else None)
    if keep:
      self._kept_gate_angle[ids] = angles
    return positions, angles

  def start_state_dict(self):
    """What draws this env's future start states, as tensors (a checkpoint
    loads it with weights_only=True): each simulation's numpy MT19937 state,
    its kept gate angle [rad] (NaN: none yet) and its clock (control steps of
    the running episode), with the simulations' seeds that identify the env."""
    states = [random_state.get_state() for random_state in self._random_states]
    return {
        "simulation_seeds": torch.as_tensor(self.simulation_seeds.astype(np.int64)),
        # the uint32 key words as int32 bits: torch has no uint32 to save
        "keys": torch.as_tensor(np.stack([s[1] for s in states]).view(np.int32)),
        "positions": torch.as_tensor([s[2] for s in states], dtype=torch.int64),
        "has_gauss": torch.as_tensor([s[3] for s in states], dtype=torch.int64),
        "cached_gaussian": torch.as_tensor([s[4] for s in states], dtype=torch.float64),
        "kept_gate_angle": torch.as_tensor(self._kept_gate_angle.copy()),
        # the 700-step clocks: a resumed run's episodes then end when the
        # interrupted run's would have, not all together 700 steps later
        "clocks": torch.as_tensor(self._step_count.copy()),
        "clocks_staggered": torch.as_tensor(self._clock_staggered.copy()),
    }

  def load_start_state_dict(self, states):
    """Restores `start_state_dict()`, or picks this env's own from a list of
    them (one per worker of a `ParallelEnv`; each worker finds its own by its
    simulations' seeds), so that a resumed run draws the start states the
    interrupted one would have. The next full reset starts every simulation
    afresh with its saved clock, so each first episode is truncated when the
    interrupted one would have been. Raises ValueError if none matches."""
    own = self.simulation_seeds.astype(np.int64)
    for state in ([states] if isinstance(states, dict) else states):
      seeds = state["simulation_seeds"].numpy()
      if seeds.shape == own.shape and (seeds == own).all():
        break
    else:
      raise ValueError(
          f"no saved start-state sampler matches this env ({self.num_envs} "
          "simulations and their seeds): it was saved by an env of another "
          "num_envs, num_workers or seed")
    keys = state["keys"].numpy().view(np.uint32)
    for i, random_state in enumerate(self._random_states):
      random_state.set_state(("MT19937", keys[i], int(state["positions"][i]),
                              int(state["has_gauss"][i]),
                              float(state["cached_gaussian"][i])))
    self._kept_gate_angle[:] = state["kept_gate_angle"].numpy()
    if "clocks" in state:  # checkpoints since session 18; applied at the next full reset
      self._resumed_clocks = (state["clocks"].numpy().copy(),
                              state["clocks_staggered"].numpy().copy())

  def stagger_clocks(self):
    """Starts every simulation's 700-step clock, at the next full reset, at a
    random step in [0, 700), as if each had been staggered: for a resumed run
    whose saved clocks are not this env's (another seed). Without it every
    episode begins at once, those that succeed are truncated together for
    the rest of the run, and each batch holds one phase of every episode
    (runs 65d, 66c: evaluations 100 -> 69 % and 99.6 -> 38 %)."""
    self._resumed_clocks = (
        self._clock_random.integers(0, termination.MAX_EPISODE_STEPS,
                                    self.num_envs),
        np.ones(self.num_envs, dtype=bool))

  def set_ranges(self, ranges, narrow_ranges=None, narrow_share=0.0):
    """Draws later episodes from `ranges` ("train", "test" or a `StartRanges`).
    In the two-stage training scheme every simulation forgets its kept gate
    angle and draws a new one at its next reset; running episodes go on.

    narrow_ranges, narrow_share: the first round(narrow_share x num_envs)
    simulations draw from narrow_ranges instead (beyond the thesis: part of
    the training kept on the train ranges once the rest has widened to the
    test ranges); narrow_share in [0, 1], 0: none."""
    if not 0 <= narrow_share <= 1:
      raise ValueError(f"narrow_share={narrow_share!r}; allowed values: [0, 1]")
    if narrow_share and narrow_ranges is None:
      raise ValueError(f"narrow_share={narrow_share!r} needs narrow_ranges "
                       "(\"train\", \"test\" or a StartRanges); got None")
    self.task.ranges = ranges
    self._narrow_ranges = None if narrow_ranges is None else start_ranges(narrow_ranges)
    self._narrow_count = int(round(narrow_share * self.num_envs))
    self._kept_gate_angle[:] = np.nan

  @property
  def narrow_share(self):
    """The share of the simulations that draw from `set_ranges`'s narrow_ranges."""
    return self._narrow_count / self.num_envs

  @property
  def gate_collides(self):
    """True when the drone collides with the gate in every simulation (the
    default and the thesis's); False after `set_gate_collisions(False)` or a
    `set_gate_solid_fraction` below 1."""
    return self._gate_solid_fraction == 1.0

  @property
  def gate_solid_fraction(self):
    """The share of the simulations in which the drone collides with the gate."""
    return self._gate_solid_fraction

  @property
  def gate_solid(self):
    """Per simulation, whether the drone collides with the gate: bool (num_envs,)."""
    return np.arange(self.num_envs) < int(round(self._gate_solid_fraction * self.num_envs))

  def set_gate_collisions(self, enabled):
    """Whether the drone collides with the gate, in every simulation. Off (a
    curriculum's first level, beyond the thesis), the drone's collision sphere
    touches nothing: it flies through bar and ring as through air, and no
    contact ends an episode; the other crashes still do."""
    self.set_gate_solid_fraction(1.0 if enabled else 0.0)

  def set_gate_solid_fraction(self, fraction):
    """The drone collides with the gate in simulations 0 .. round(fraction *
    num_envs) - 1 and flies through it in the others (a curriculum that makes
    a ghost gate solid by degrees, beyond the thesis). The observation does not
    say which, so one policy serves both. The first call below 1 gives the two
    contact fields per-simulation values (`Batch.expand`); the default,
    colliding everywhere, never does."""
    fraction = float(fraction)
    if not 0.0 <= fraction <= 1.0:
      raise ValueError(f"fraction={fraction!r}; allowed values: [0, 1]")
    if fraction == self._gate_solid_fraction:
      return
    self._gate_solid_fraction = fraction
    solid = self.gate_solid
    geom = self._collision_geom
    for field in ("geom_contype", "geom_conaffinity"):
      values = self._batch.expand(field)
      values[solid, geom] = getattr(self.model, field)[geom]
      values[~solid, geom] = 0

  def set_start_states(self, ids, drone_positions, gate_angles):
    """Puts simulations `ids` at rest: the drone level at `drone_positions`
    [m, world, (len(ids), 3)], the gate at hinge angles `gate_angles` [rad]."""
    ids = np.asarray(ids, dtype=np.int64)
    # The integration state mj_resetData gives, written as rows: the state
    # Batch.reset makes, without its per-simulation mj_resetData (measured
    # 0.8 ms a step for the ~50 resets of 1024 randomly flown drones).
    self._state[ids] = self._default_state
    d = self._drone_qpos
    self._qpos[ids, d:d + 3] = drone_positions
    self._qpos[ids, d + 3:d + 7] = _LEVEL_QUATERNION
    self._qpos[ids, self._hinge_qpos] = gate_angles
    self._batch.forward(ids)
    self._step_count[ids] = 0
    self._warning_count[ids] = self._divergence_warnings()[ids]

  # --- TorchRL -----------------------------------------------------------------

  def _reset(self, tensordict=None, **kwargs):
    reset = None if tensordict is None else tensordict.get("_reset", None)
    if reset is None:
      ids = np.arange(self.num_envs)
    else:
      ids = np.flatnonzero(reset.reshape(self.num_envs).cpu().numpy())
    if reset is None:
      self._clock_staggered[:] = False
    resumed_clocks = None
    if len(ids) == self.num_envs:  # a full reset (a ParallelEnv worker's mask is all True)
      resumed_clocks, self._resumed_clocks = self._resumed_clocks, None
    stagger = ids[(self._step_count[ids] >= termination.MAX_EPISODE_STEPS)
                  & ~self._clock_staggered[ids]] if self._staggered_start else ids[:0]
    if len(ids):
      self.set_start_states(ids, *self._draw_start_states(ids))
    if len(stagger):
      self._step_count[stagger] = self._clock_random.integers(
          0, termination.MAX_EPISODE_STEPS, len(stagger))
      self._clock_staggered[stagger] = True
    if resumed_clocks is not None:
      self._step_count[:], self._clock_staggered[:] = resumed_clocks
    false = torch.zeros((self.num_envs, 1), dtype=torch.bool,
                        device=self.device)
    return self._output(false, false)

  def _step(self, tensordict):
    action = tensordict.get("action")
    diverged = np.zeros(self.num_envs, dtype=bool)
    if self._rate_law is None:
      self._ctrl[:] = rotor_thrusts(action, self.batch_size)
      self._advance(self._n_substeps, diverged)
    else:
      setpoints = torch.from_numpy(checked_action(
          action, self.batch_size, self._action_low, self._action_high,
          "c in m/s^2 and 3 body-rate setpoints in rad/s"))
      thrust, rates_setpoint = setpoints[:, :1], setpoints[:, 1:]
      rates = self._sensor_columns["drone", "body_rates"]
      for _ in range(self._n_substeps):
        measured = torch.from_numpy(np.array(self._sensordata[:, rates]))
        self._ctrl[:] = self._rate_law.rotor_thrusts(
            thrust, self._rate_law.torque(rates_setpoint, measured)).numpy()
        self._advance(1, diverged)
    self._step_count += 1

    diverged |= self._newly_diverged()
    if diverged.any():
      # A finite state (the model's default) until the caller's reset draws a
      # start state; drawing one here would shift the simulation's seed stream.
      ids = np.flatnonzero(diverged)
      self._batch.reset(ids)
      self._warning_count[ids] = self._divergence_warnings()[ids]

    s = self._sensordata
    col = self._sensor_columns
    crashed = termination.crash_mask(
        s[:, col["drone", "position"]], s[:, col["drone", "quaternion"]],
        s[:, col["gate", "position"]], s[:, self._contact_column])
    terminated = crashed | diverged
    truncated = ~terminated & (self._step_count
                               >= termination.MAX_EPISODE_STEPS)
    out = self._output(
        torch.from_numpy(terminated[:, None]).to(self.device),
        torch.from_numpy(truncated[:, None]).to(self.device))
    out.set("reward", torch.zeros((self.num_envs, 1), dtype=self._dtype,
                                  device=self.device))
    return out

  def _advance(self, nstep, diverged):
    """Steps every simulation `nstep` substeps; marks those MuJoCo raised in."""
    try:
      self._batch.step(nstep=nstep, stage=_VEL)
    except mujoco.batch.SimulationError as error:
      # They kept their previous state; the others ran to completion.
      diverged[error.ids] = True

  def _divergence_warnings(self):
    return self._batch.warning[:, _DIVERGENCE_WARNINGS, 1].sum(axis=1)

  def _newly_diverged(self):
    count = self._divergence_warnings()
    diverged = count > self._warning_count
    self._warning_count = count
    # MuJoCo checks qpos, qvel and qacc before each substep; a state that the
    # last substep made non-finite shows in the readings computed from it. A
    # row sum is finite only if every reading is (one reduction, not two).
    diverged |= ~np.isfinite(self._sensordata.sum(axis=1))
    return diverged

  def _output(self, terminated, truncated):
    readings = torch.from_numpy(np.array(self._sensordata)).to(
        device=self.device, dtype=self._dtype)
    td = TensorDict({}, batch_size=self.batch_size, device=self.device)
    for key, columns in self._sensor_columns.items():
      td.set(key, readings[:, columns])
    td.set("terminated", terminated)
    td.set("truncated", truncated)
    td.set("done", terminated | truncated)
    return td

  def gate_contacts(self):
    """Number of drone-gate contacts in each simulation's current state."""
    return self._sensordata[:, self._contact_column].astype(np.int64)
