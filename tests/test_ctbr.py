"""The CTBR controller: eq. 3.1 and the rotor map by hand, then closed loop in MuJoCo."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from agile_rl.envs import BatchedGateEnv, make_env
from agile_rl.envs import crazyflie as cf
from agile_rl.objectives.config import PPOConfig
from agile_rl.transforms.ctbr import C_MAX, PREVIOUS_RATES_KEY, CTBRController

J = cf.INERTIA
P = np.array([25.0, 25.0, 10.0])
D = np.array([1.0, 1.0, 1.0])
HOVER_A0 = 2 * cf.GRAVITY / C_MAX - 1  # SPEC: ~ -0.117


def test_setpoint_maps():
  ctbr = CTBRController()
  assert abs(C_MAX - 22.222) < 1e-3 and abs(HOVER_A0 + 0.117) < 1e-3
  thrust, rates = ctbr.setpoints(torch.tensor(
      [[-1.0, 0.0, 0.0, 0.0], [1.0, 1.0, -1.0, 1.0], [HOVER_A0, 0.1, 0.2, -0.5],
       [3.0, -7.0, 0.0, 0.0]], dtype=torch.float64))
  np.testing.assert_allclose(thrust[:, 0], [0.0, C_MAX, cf.GRAVITY, C_MAX])
  np.testing.assert_allclose(rates, [[0, 0, 0], [10, -10, 3], [1, 2, -1.5],
                                     [-10, 0, 0]])


def test_torque_matches_eq_3_1_by_hand():
  w_des = np.array([1.0, -2.0, 0.5])
  w = np.array([0.3, 0.4, -0.2])
  w_prev = np.array([0.1, 0.5, -0.1])
  dt = 1 / 60
  gyro = np.cross(w, J * w)
  backward = J * P * (w_des - w) + gyro - J * D * (w - w_prev) / dt
  implicit = J * P * (w_des - w) / (1 + D) + gyro
  t = lambda x: torch.tensor(x)
  np.testing.assert_allclose(
      CTBRController(derivative="backward").torque(t(w_des), t(w), t(w_prev)),
      backward, rtol=1e-12)
  np.testing.assert_allclose(
      CTBRController().torque(t(w_des), t(w)), implicit, rtol=1e-12)
  # the implicit form is eq. 3.1 with the acceleration it commands itself
  acceleration = (implicit - gyro) / J
  np.testing.assert_allclose(
      J * P * (w_des - w) + gyro - J * D * acceleration, implicit, rtol=1e-12)


def test_rotor_map_inverts_exactly_without_saturation():
  ctbr = CTBRController()
  rng = np.random.default_rng(0)
  thrust = torch.tensor(rng.uniform(8.0, 12.0, (100, 1)))
  torque = torch.tensor(rng.uniform(-1, 1, (100, 3)) * [2e-4, 2e-4, 1e-4])
  f = ctbr.rotor_thrusts(thrust, torque).numpy()
  assert (f > 0).all() and (f < cf.MAX_ROTOR_THRUST).all()
  wrench = f @ cf.ALLOCATION.T
  np.testing.assert_allclose(wrench[:, 0], cf.MASS * thrust[:, 0].numpy(),
                             rtol=1e-12)
  np.testing.assert_allclose(wrench[:, 1:], torque.numpy(), rtol=1e-9,
                             atol=1e-15)


def test_saturation_keeps_thrust_and_torque_direction():
  ctbr = CTBRController()
  rng = np.random.default_rng(1)
  thrust = torch.tensor(rng.uniform(0.0, C_MAX, (500, 1)))
  torque = torch.tensor(rng.normal(size=(500, 3)) * [5e-3, 5e-3, 5e-3])
  f = ctbr.rotor_thrusts(thrust, torque).numpy()
  assert (f >= 0).all() and (f <= cf.MAX_ROTOR_THRUST + 1e-15).all()
  wrench = f @ cf.ALLOCATION.T
  np.testing.assert_allclose(wrench[:, 0], cf.MASS * thrust[:, 0].numpy(),
                             rtol=1e-9, atol=1e-12)
  # the torque delivered is the asked one scaled by s in [0, 1]
  asked = torque.numpy()
  scale = (wrench[:, 1:] * asked).sum(1) / (asked * asked).sum(1)
  assert (scale >= -1e-12).all() and (scale <= 1 + 1e-9).all()
  np.testing.assert_allclose(wrench[:, 1:], scale[:, None] * asked, atol=1e-12)
  # scaled only as far as needed: some rotor sits at a limit
  saturated = scale < 1 - 1e-9
  assert saturated.sum() > 100
  at_limit = (np.isclose(f, 0, atol=1e-12)
              | np.isclose(f, cf.MAX_ROTOR_THRUST, atol=1e-12)).any(1)
  assert at_limit[saturated].all()


def closed_loop(action, steps, ctbr=None, start=(0.0, 0.0, 3.0)):
  """Flies one drone with a constant policy action; returns its body rates
  [rad/s] and positions [m] after each control step."""
  ctbr = ctbr or CTBRController()
  rate_law = ctbr.law if ctbr.rate_loop == "physics" else None
  env = TransformedEnv(BatchedGateEnv(1, seed=0, dtype=torch.float64,
                                      rate_law=rate_law), ctbr)
  td = env.reset()
  env.base_env.set_start_states([0], np.array([start]), [0.0])
  td = env.reset(TensorDict({"_reset": torch.zeros(1, 1, dtype=torch.bool)}, [1]))
  rates, positions = [], []
  for _ in range(steps):
    td["action"] = torch.tensor([action], dtype=torch.float32)
    td = env.step(td)["next"]
    rates.append(td["drone", "body_rates"][0].numpy().copy())
    positions.append(td["drone", "position"][0].numpy().copy())
  return np.array(rates), np.array(positions)


@pytest.mark.parametrize("rate_loop", ["control", "physics"])
def test_hover_command_holds_position(rate_loop):
  _, positions = closed_loop([HOVER_A0, 0, 0, 0], 120,
                             CTBRController(rate_loop=rate_loop))
  assert np.linalg.norm(positions - [0.0, 0.0, 3.0], axis=1).max() < 0.01


@pytest.mark.parametrize("rate_loop", ["control", "physics"])
@pytest.mark.parametrize("axis, time_constant, d_gain",
                         [(0, 0.08, 1.0), (1, 0.08, 1.0), (2, 0.2, 1.0),
                          (0, 0.04, 0.0), (2, 0.1, 0.0)])
def test_rate_step_is_tracked_with_its_gain(axis, time_constant, d_gain, rate_loop):
  """A 1 rad/s step: 90 % within 2.3 time constants (1 + D) / P, plus a
  control step of sampling delay; roll and pitch within 0.2 s."""
  action = [HOVER_A0, 0.0, 0.0, 0.0]
  action[1 + axis] = 1.0 / CTBRController().omega_max[axis].item()
  rates, _ = closed_loop(action, 60, CTBRController(rate_loop=rate_loop,
                                                    d_gains=(d_gain,) * 3))
  reached = np.flatnonzero(rates[:, axis] >= 0.9)[0] + 1
  seconds = reached / 60
  assert seconds <= 2.3 * time_constant + 1 / 60
  if axis < 2:
    assert seconds <= 0.2
  assert abs(rates[-1, axis] - 1.0) < 0.02  # settles on the setpoint
  assert np.abs(np.delete(rates, axis, 1)).max() < 0.05  # other axes quiet


def test_backward_difference_with_d_1_diverges():
  """The evidence for the default: eq. 3.1 sampled literally, D = 1."""
  ctbr = CTBRController(derivative="backward")
  rates, _ = closed_loop([HOVER_A0, 0.1, 0, 0], 20, ctbr)
  error = np.abs(rates[:, 0] - 1.0)
  assert error[10:].max() > 1.0 and error[-1] > error[4]
  stable = CTBRController(derivative="backward", d_gains=(0.3, 0.3, 0.3))
  rates, _ = closed_loop([HOVER_A0, 0.1, 0, 0], 40, stable)
  assert abs(rates[-1, 0] - 1.0) < 0.02


def test_backward_memory_is_cleared_on_partial_reset():
  ctbr = CTBRController(derivative="backward", d_gains=(0.3, 0.3, 0.3))
  env = TransformedEnv(BatchedGateEnv(3, seed=0, dtype=torch.float64), ctbr)
  check_env_specs(env)
  td = env.reset()
  assert (td[PREVIOUS_RATES_KEY] == td["drone", "body_rates"]).all()
  for _ in range(10):
    td["action"] = torch.tensor([[HOVER_A0, 0.2, -0.1, 0.3]] * 3)
    out = env.step(td)
    # the memory after a step holds the rates the controller used in it
    torch.testing.assert_close(out["next", PREVIOUS_RATES_KEY],
                               td["drone", "body_rates"])
    td = out["next"]
  before = td[PREVIOUS_RATES_KEY].clone()
  assert before.abs().min() > 0
  td.set("_reset", torch.tensor([[False], [True], [False]]))
  td = env.reset(td)
  torch.testing.assert_close(td[PREVIOUS_RATES_KEY][[0, 2]], before[[0, 2]])
  assert (td[PREVIOUS_RATES_KEY][1] == 0).all()


def test_physics_rate_loop_tracks_closer_to_continuous_time():
  """At 240 Hz the sampled loop is nearer the continuous first-order response
  1 - exp(-t / 0.08 s) than at 60 Hz."""
  action = [HOVER_A0, 0.1, 0.0, 0.0]
  t = np.arange(1, 13) / 60
  ideal = 1 - np.exp(-t / 0.08)
  errors = {}
  for rate_loop in ("control", "physics"):
    rates, _ = closed_loop(action, 12, CTBRController(rate_loop=rate_loop))
    errors[rate_loop] = np.abs(rates[:, 0] - ideal).max()
  assert errors["physics"] < errors["control"]
  assert errors["physics"] < 0.05


def test_check_env_specs_physics_rate_loop():
  for workers in (1, 2):
    env = make_env(4, workers, rate_loop="physics", seed=0)
    check_env_specs(env)
    env.close()


@pytest.mark.parametrize("rate_loop", ["control", "physics"])
def test_yaw_rate_max_zero_holds_the_heading(rate_loop):
  """make_env(yaw_rate_max=0): a full yaw command leaves the yaw rate at zero;
  with SPEC's 3 rad/s the same command turns the drone."""
  def yaw_rates(yaw_rate_max):
    env = make_env(2, rate_loop=rate_loop, yaw_rate_max=yaw_rate_max, seed=0)
    td = env.reset()
    rates = []
    for _ in range(30):
      td["action"] = torch.tensor([[HOVER_A0, 0.0, 0.0, 1.0]] * 2)
      td = env.step(td)["next"]
      rates.append(td["drone", "body_rates"][:, 2].numpy().copy())
    env.close()
    return np.array(rates)
  assert np.abs(yaw_rates(0.0)).max() < 1e-3
  assert (yaw_rates(3.0)[-1] > 2.5).all()


def test_bad_controller_arguments():
  with pytest.raises(ValueError, match=r"yaw_rate_max=-1.0; allowed values: >= 0 rad/s"):
    make_env(4, yaw_rate_max=-1.0)
  with pytest.raises(ValueError, match=r"yaw_rate_max=-0.5; allowed values: >= 0 rad/s"):
    PPOConfig(yaw_rate_max=-0.5)
  with pytest.raises(ValueError, match=r"d_gains=\(1.0, -1.0, 1.0\); allowed values: three gains >= 0"):
    make_env(4, rate_d_gains=(1.0, -1.0, 1.0))
  with pytest.raises(ValueError, match="rate_d_gains=\\(0.0, 0.0\\); allowed values"):
    PPOConfig(rate_d_gains=(0.0, 0.0))
  with pytest.raises(ValueError, match="rate_loop='fast'.*'control', 'physics'"):
    CTBRController(rate_loop="fast")
  with pytest.raises(ValueError, match="needs derivative='implicit'"):
    CTBRController(rate_loop="physics", derivative="backward")
  with pytest.raises(ValueError, match="derivative='forward'.*'implicit', 'backward'"):
    CTBRController(derivative="forward")
  with pytest.raises(ValueError, match="c_max=30.*allowed values"):
    CTBRController(c_max=30.0)
