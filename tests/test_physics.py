"""Physics of the scene, on real MuJoCo: each test asserts a number from first principles."""

import mujoco
import numpy as np
import pytest
import scipy.special
import torch

from agile_rl.envs import BatchedGateEnv, ComposerGateEnv
from agile_rl.envs import crazyflie as cf
from agile_rl.envs.swinging_gate import BAR_LENGTH, HINGE_POSITION
from agile_rl.envs.task import CONTROL_TIMESTEP

from conftest import fly, start_composer

HOVER = np.full(4, cf.HOVER_ROTOR_THRUST)
PITCH = np.array([-1.0, -1.0, 1.0, 1.0])  # +tau_y: nose down (eq. 1.40)
ROLL = np.array([1.0, -1.0, -1.0, 1.0])   # +tau_x
YAW = np.array([1.0, -1.0, 1.0, -1.0])    # +tau_z


def batched(start, gate_angle=0.0, **kwargs):
  env = BatchedGateEnv(1, seed=0, dtype=torch.float64, **kwargs)
  env.reset()
  env.set_start_states([0], np.asarray([start], float), [gate_angle])
  return env


@pytest.mark.parametrize("kind", ["batched", "composer"])
def test_hover_thrust_holds_position(kind):
  start = [0.0, 0.0, 3.0]
  if kind == "batched":
    env = batched(start)
  else:
    env = ComposerGateEnv(seed=0, dtype=torch.float64)
    start_composer(env, start, 0.0)
  steps = round(2.0 / CONTROL_TIMESTEP)
  out = fly(env, [HOVER] * steps)
  assert len(out) == steps and not out[-1]["done"].any()
  drift = max(np.linalg.norm(td["drone", "position"].reshape(3).numpy() - start)
              for td in out)
  assert drift < 0.01
  env.close()


def test_zero_thrust_falls_freely():
  z0 = 6.0
  env = batched([0.0, 0.0, z0])
  steps = 60  # 1 s: a 4.9 m fall, still above the 0.2 m altitude limit
  out = fly(env, [np.zeros(4)] * steps)
  assert len(out) == steps
  t = steps * CONTROL_TIMESTEP
  fallen = z0 - out[-1]["drone", "position"][0, 2].item()
  expected = cf.GRAVITY * t ** 2 / 2
  assert abs(fallen - expected) < 0.01 * expected
  velocity = out[-1]["drone", "linear_velocity"][0, 2].item()
  assert abs(velocity + cf.GRAVITY * t) < 0.01 * cf.GRAVITY * t


def test_gate_at_rest_hangs_below_hinge():
  env = batched([-2.0, 0.0, 3.0], gate_angle=0.0)
  out = fly(env, [HOVER] * 120)
  rest = HINGE_POSITION - [0.0, 0.0, BAR_LENGTH]
  np.testing.assert_allclose(rest, [2.0, 0.0, 3.0])
  for td in (out[0], out[-1]):
    assert np.abs(td["gate", "position"][0].numpy() - rest).max() < 1e-3


def test_released_gate_swings_in_the_y_z_plane_with_the_pendulum_period():
  theta0 = 1.0
  env = batched([-2.0, 0.0, 3.0], gate_angle=theta0)
  out = fly(env, [HOVER] * 400)
  gate = np.stack([td["gate", "position"][0].numpy() for td in out])
  velocity = np.stack([td["gate", "linear_velocity"][0].numpy() for td in out])
  angle = np.array([td["gate", "angle"][0, 0].item() for td in out])
  assert np.abs(gate[:, 0] - 2.0).max() < 1e-9
  assert np.abs(velocity[:, 0]).max() < 1e-9
  # the ring centre stays on its circle about the hinge
  radius = np.linalg.norm(gate[:, 1:] - HINGE_POSITION[1:], axis=1)
  assert np.abs(radius - BAR_LENGTH).max() < 1e-6
  np.testing.assert_allclose(gate[:, 1], HINGE_POSITION[1] + BAR_LENGTH
                             * np.sin(angle), atol=1e-9)
  # Period from the upward zero crossings of the hinge angle, against the
  # physical pendulum's exact one, T = 4 sqrt(I / (m g d)) K(sin^2(theta0 / 2)),
  # with I, m, d of the compiled model.
  crossings = np.flatnonzero((angle[:-1] < 0) & (angle[1:] >= 0))
  period = np.diff(crossings).mean() * CONTROL_TIMESTEP
  model = env.model
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  hinge = model.joint("gate/hinge").dofadr[0]
  mass_matrix = np.zeros((model.nv, model.nv))
  mujoco.mj_fullM(model, data, mass_matrix)
  inertia = mass_matrix[hinge, hinge]
  pendulum = model.body("gate/pendulum")
  mass = pendulum.subtreemass[0]
  lever = np.linalg.norm(data.subtree_com[pendulum.id] - HINGE_POSITION)
  small_angle = 2 * np.pi * np.sqrt(inertia / (mass * cf.GRAVITY * lever))
  assert 2.4 < small_angle < 2.6  # SPEC: ~2.5 s
  exact = 4 * np.sqrt(inertia / (mass * cf.GRAVITY * lever)) * scipy.special.ellipk(
      np.sin(theta0 / 2) ** 2)
  assert abs(period - exact) < 1.5 * CONTROL_TIMESTEP
  # small friction only: the amplitude after ~2.5 periods is within 1 %
  assert abs(angle).max() > 0.99 * theta0


@pytest.mark.parametrize("pattern, axis", [(ROLL, 0), (PITCH, 1), (YAW, 2)])
def test_rotor_map_gives_the_thesis_torques(pattern, axis):
  """A differential thrust d*pattern gives the body angular acceleration J^-1 tau
  of eq. 1.40 about one axis only."""
  d = 0.002
  env = batched([0.0, 0.0, 3.0])
  out = fly(env, [HOVER + d * pattern])
  rates = out[0]["drone", "body_rates"][0].numpy()
  torque = cf.ALLOCATION[1:] @ (HOVER + d * pattern)
  expected = torque / cf.INERTIA * CONTROL_TIMESTEP
  arm = np.sqrt(2) / 2 * cf.ARM_LENGTH
  lever = cf.YAW_COEFFICIENT if axis == 2 else arm
  assert abs(torque[axis] - 4 * d * lever) < 1e-12
  np.testing.assert_allclose(rates, expected, rtol=1e-3, atol=1e-9)


def test_collision_sphere_is_larger_than_the_frame():
  env = BatchedGateEnv(1, seed=0)
  model = env.model
  sphere = model.geom("crazyflie/collision")
  propeller = model.geom("crazyflie/propeller_1")
  reach = np.linalg.norm(propeller.pos[:2]) + propeller.size[0]
  assert sphere.size[0] == cf.COLLISION_RADIUS > reach
  assert model.body("crazyflie/body").mass[0] == cf.MASS
  assert model.body("crazyflie/").subtreemass[0] == cf.MASS
  np.testing.assert_allclose(model.body("crazyflie/body").inertia, cf.INERTIA)


def _doublet(t, start, n):
  """+1 for n steps, -1 for 2n, +1 for n: tilt, then back to level at rest."""
  k = t - start
  return 1 if 0 <= k < n or 3 * n <= k < 4 * n else -1 if n <= k < 3 * n else 0


def gentle_manoeuvre():
  """700 steps of rotor thrusts [N]: climb, pitch and roll doublets, a yaw pulse."""
  thrusts = []
  for t in range(700):
    yaw = 1 if 300 <= t < 320 else -1 if 320 <= t < 340 else 0
    thrusts.append(HOVER * 1.002 + 0.0008 * PITCH * _doublet(t, 0, 6)
                   + 0.0005 * ROLL * _doublet(t, 150, 6) + 0.0005 * YAW * yaw)
  return thrusts


def test_timestep_convergence():
  """Halving the physics timestep moves a whole open-loop episode by < 1 cm:
  the justification of PHYSICS_TIMESTEP and INTEGRATOR."""
  trajectories = []
  for dt in (1 / 240, 1 / 480):
    env = batched([-2.0, -1.5, 3.0], gate_angle=0.5, physics_timestep=dt)
    out = fly(env, gentle_manoeuvre(), stop_when_done=False)
    assert not any(td["terminated"].any() for td in out)
    assert out[-1]["truncated"].all()
    trajectories.append(np.stack([td["drone", "position"][0].numpy()
                                  for td in out]))
  coarse, fine = trajectories
  assert np.linalg.norm(coarse[-1] - coarse[0]) > 1.0  # it does fly somewhere
  assert np.linalg.norm(coarse - fine, axis=1).max() < 0.01
