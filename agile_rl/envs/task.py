"""The swinging-gate task: fly a Crazyflie through a swinging ring to a hover point.

One definition of the scene, its start states and its termination, used by the
composer `Environment` (viewer, rendering, reference) and compiled into the
model that `BatchedGateEnv` steps in bulk.
"""

import numpy as np
from dm_control import composer

from agile_rl.envs import termination
from agile_rl.envs.arena import FlightArena
from agile_rl.envs.crazyflie import Crazyflie
from agile_rl.envs.initial_state import (DRONE_NOMINAL_POSITION,
                                         TARGET_POSITION, draw_start_states,
                                         start_ranges)
from agile_rl.envs.swinging_gate import HINGE_POSITION, SwingingGate

CONTROL_TIMESTEP = 1 / 60
"""Control period [s]: the policy acts at 60 Hz."""
PHYSICS_TIMESTEP = 1 / 240
"""Physics step [s]: 4 substeps per control step. With the Euler integrator,
halving it moves a whole open-loop episode by well under 1 cm
(tests/test_physics.py::test_timestep_convergence)."""
INTEGRATOR = "euler"
"""MuJoCo's semi-implicit Euler: the cheapest integrator, and accurate enough
here (see PHYSICS_TIMESTEP); nothing in the scene is stiff."""

_INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")


class SwingingGateTask(composer.Task):
  """Crazyflie, swinging gate and arena, with start-state sampling and termination.

  Args:
    ranges: start-state ranges, "train" or "test" (SPEC section 2), or a
      `StartRanges`.
    training: True for the thesis's two-stage scheme: each environment draws
      its gate angle once and keeps it across resets, the drone's position is
      redrawn every episode. False (evaluation): both are redrawn every episode.
    physics_timestep: MuJoCo timestep [s]; CONTROL_TIMESTEP must be a multiple.
    integrator: MuJoCo integrator, one of "euler", "rk4", "implicit",
      "implicitfast".

  The action is the four rotor thrusts [N], clipped by MuJoCo to [0, 0.15].
  The task's own reward is 0: reward terms are TorchRL transforms
  (agile_rl.transforms) so that they can be recombined.
  """

  def __init__(self, ranges="train", training=True,
               physics_timestep=PHYSICS_TIMESTEP, integrator=INTEGRATOR):
    self._ranges = start_ranges(ranges)
    if integrator not in _INTEGRATORS:
      raise ValueError(f"integrator={integrator!r}; allowed values: "
                       f"{', '.join(map(repr, _INTEGRATORS))}")
    self._training = bool(training)
    self._kept_gate_angle = None
    self._step_count = 0
    self._crashed = False

    self._arena = FlightArena()
    self._drone = Crazyflie()
    self._gate = SwingingGate()
    drone_frame = self._arena.add_free_entity(self._drone)
    drone_frame.pos = DRONE_NOMINAL_POSITION
    self._drone_joint = drone_frame.freejoint
    gate_frame = self._arena.attach(self._gate)
    gate_frame.pos = HINGE_POSITION

    root = self._arena.mjcf_model
    root.option.integrator = integrator
    # composer's arena pads massless bodies to 1e-5 kg; that pad on the drone's
    # attachment frame would make the drone 0.04 % heavier than SPEC's 0.027 kg
    # (a 0.25 m sag per episode at hover thrust).
    root.compiler.boundmass = 0
    root.compiler.boundinertia = 0
    # Contacts only ever end an episode, so no-slip refinement buys nothing.
    root.option.noslip_iterations = 0
    # MuJoCo's default arena is ~13 MB per MjData; this 7-dof scene with a few
    # contacts needs a few KB, and a batch keeps one MjData per simulation.
    root.size.memory = "256K"
    # "found": the number of drone-gate contacts (bar or any ring segment).
    self._contact_sensor = root.sensor.add(
        "contact", name="drone_gate_contact", body1=self._drone.body,
        subtree2=self._gate.pendulum, data="found", num=1)
    self.set_timesteps(control_timestep=CONTROL_TIMESTEP,
                       physics_timestep=physics_timestep)

    self._drone.observables.enable_all()
    self._gate.observables.enable_all()
    self._task_observables = {
        "gate_contacts": composer.observation.observable.MJCFFeature(
            "sensordata", self._contact_sensor)}
    for obs in self._task_observables.values():
      obs.enabled = True

  # --- structure ---------------------------------------------------------

  @property
  def root_entity(self):
    return self._arena

  @property
  def drone(self):
    return self._drone

  @property
  def gate(self):
    return self._gate

  @property
  def drone_joint(self):
    """The drone's free joint: qpos = position [m] (world) + quaternion (w x y z)."""
    return self._drone_joint

  @property
  def contact_sensor(self):
    return self._contact_sensor

  @property
  def ranges(self):
    """The `StartRanges` episodes draw from; settable (e.g. by a curriculum)."""
    return self._ranges

  @ranges.setter
  def ranges(self, ranges):
    self._ranges = start_ranges(ranges)

  @property
  def training(self):
    return self._training

  @property
  def target_position(self):
    """Hover point, world frame [m]."""
    return TARGET_POSITION.copy()

  @property
  def task_observables(self):
    return self._task_observables

  # --- episode -----------------------------------------------------------

  def initialize_episode(self, physics, random_state):
    kept = self._kept_gate_angle if self._training else None
    drone_positions, gate_angles = draw_start_states(
        [random_state], self._ranges, None if kept is None else [kept])
    if self._training:
      self._kept_gate_angle = float(gate_angles[0])
    self.set_start_state(physics, drone_positions[0], gate_angles[0])

  def set_start_state(self, physics, drone_position, gate_angle):
    """Puts the drone level at `drone_position` [m, world], at rest, and the
    gate at rest at hinge angle `gate_angle` [rad]."""
    self._drone.set_pose(physics, position=drone_position,
                         quaternion=[1.0, 0.0, 0.0, 0.0])
    self._drone.set_velocity(physics, velocity=np.zeros(3),
                             angular_velocity=np.zeros(3))
    hinge = physics.bind(self._gate.hinge)
    hinge.qpos = gate_angle
    hinge.qvel = 0.0
    self._step_count = 0
    self._crashed = False

  def reset_kept_gate_angle(self):
    """Forgets the kept gate angle: the next episode draws a new one."""
    self._kept_gate_angle = None

  def after_step(self, physics, random_state):
    self._step_count += 1
    # Evaluated once here; termination and discount both read it.
    self._crashed = self.crashed(physics)

  def crashed(self, physics):
    """Whether SPEC section 3's early-termination conditions hold now."""
    return bool(termination.crash_mask(
        physics.bind(self._drone.sensors["position"]).sensordata,
        physics.bind(self._drone.sensors["quaternion"]).sensordata,
        physics.bind(self._gate.sensors["position"]).sensordata,
        physics.bind(self._contact_sensor).sensordata[0]))

  def should_terminate_episode(self, physics):
    return (self._crashed
            or self._step_count >= termination.MAX_EPISODE_STEPS)

  def get_discount(self, physics):
    # 0 marks a crash (terminated); 1 at the step limit marks a truncation.
    return 0.0 if self._crashed else 1.0

  def get_reward(self, physics):
    return 0.0


def make_composer_env(ranges="train", seed=None, training=True, **task_kwargs):
  """The composer `Environment` of the task (viewer, rendering, reference).

  Args:
    ranges: "train" or "test" start ranges.
    seed: seed of composer's random state (None: nondeterministic).
    training: the two-stage start scheme (see `SwingingGateTask`).
    **task_kwargs: `physics_timestep`, `integrator`.

  A diverging simulation ends the episode with discount 0 (a crash) instead of
  raising. The MJCF is compiled once: nothing in it changes between episodes,
  and recompiling (composer's default) costs ~45 ms a reset.
  """
  task = SwingingGateTask(ranges=ranges, training=training, **task_kwargs)
  return composer.Environment(
      task, random_state=seed, strip_singleton_obs_buffer_dim=True,
      raise_exception_on_physics_error=False,
      recompile_mjcf_every_episode=False)
