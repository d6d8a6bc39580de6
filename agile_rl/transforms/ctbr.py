"""The CTBR low-level controller (thesis section 3.2.3): collective thrust and body
rates in, four rotor thrusts out, as a TorchRL action transform.

Policy action a in [-1, 1]^4 (SPEC section 4):
    c      = (a0 + 1) / 2 * c_max            mass-normalised collective thrust [m/s^2]
    w_des  = a[1:4] * omega_max              body-rate setpoint [rad/s], body frame
Rate law (eq. 3.1), PD in parallel form with feedback linearisation and the
derivative on the measured rates w (no derivative kick):
    tau = J P (w_des - w) + w x J w - J D dw/dt
Rotor map (eq. 1.39-1.40): (m c, tau) = ALLOCATION @ f, solved for f.

How dw/dt is evaluated ("derivative"):
  "implicit" (default): with feedback linearisation the body's angular
    acceleration is the one the law commands, J dw/dt = tau - w x J w, so the
    law is solved for it: tau = J P (w_des - w) / (1 + D) + w x J w. This is
    eq. 3.1 in continuous time: time constants (1 + D) / P, 0.08 s for roll
    and pitch, 0.2 s for yaw.
  "backward": the literal sampled form, dw/dt = (w_t - w_{t-1}) / dt from the
    previous control step's measured rates, kept in the tensordict under
    ``("controller", "previous_body_rates")``. Its closed-loop poles, the
    roots of z^2 - (1 - dt P - D) z - D, multiply to -D: with SPEC's D = 1 one
    lies outside the unit circle (z = -1.23 at 60 Hz for P = 25), so the rate
    oscillates with growing amplitude at any sampling rate; use it with D < 1.
Where the rate loop runs ("rate_loop"):
  "control" (default): once per control step (60 Hz), the policy's rate, with
    the rotor thrusts held over the 4 physics substeps; the base env's action
    stays the four rotor thrusts, so any base env works.
  "physics": at every physics substep (240 Hz) on the substep's gyro reading,
    inside `BatchedGateEnv(rate_law=...)`, whose action is then (c, w_des);
    `make_env(..., rate_loop="physics")` builds that pairing. Implicit
    derivative only.

Saturation keeps the collective thrust and scales the torque vector down (all
three axes by one factor, so its direction is kept) until every rotor lies in
[0, MAX_ROTOR_THRUST]; c in [0, c_max] means the thrust alone always fits.
"""

import torch
from torchrl.data import Bounded, Unbounded
from torchrl.envs.transforms import Transform

from agile_rl.envs import crazyflie as cf
from agile_rl.envs.task import CONTROL_TIMESTEP
from agile_rl.transforms.episode_memory import carry_over

C_MAX = 4 * cf.MAX_ROTOR_THRUST / cf.MASS
"""Largest mass-normalised collective thrust [m/s^2] (~22.2)."""
OMEGA_MAX = (10.0, 10.0, 3.0)
"""Body-rate setpoints at |a| = 1 [rad/s]: roll, pitch, yaw. Roll and pitch
allow a half flip in ~0.3 s; yaw is slow, as the task needs little of it."""
P_GAINS = (25.0, 25.0, 10.0)
"""Proportional rate gains of eq. 3.1 [1/s]."""
D_GAINS = (1.0, 1.0, 1.0)
"""Derivative rate gains of eq. 3.1 [-]."""
SPEC_CONTROLLER = {"rate_loop": "control", "rate_d_gains": D_GAINS,
                   "yaw_rate_max": OMEGA_MAX[2]}
"""SPEC's controller as `make_env` keyword arguments: the rate loop at the
60 Hz control rate, D gains [-], yaw-rate setpoint at |a3| = 1 [rad/s]; a
policy file without these options was trained with them."""
PREVIOUS_RATES_KEY = ("controller", "previous_body_rates")
_DERIVATIVES = ("implicit", "backward")
_RATE_LOOPS = ("control", "physics")


class RateLaw:
  """Eq. 3.1 and the rotor map on plain tensors (any batch shape, any float dtype).

  Args:
    c_max: collective thrust [m/s^2] at a0 = 1 (a0 = -1 is zero thrust).
    omega_max: (roll, pitch, yaw) rate setpoints [rad/s] at a = 1.
    p_gains, d_gains: diagonal gains P [1/s] and D [-] of eq. 3.1.
    derivative: "implicit" or "backward", see the module docstring.
    dt: period [s] of the backward difference.
  """

  def __init__(self, c_max=C_MAX, omega_max=OMEGA_MAX, p_gains=P_GAINS,
               d_gains=D_GAINS, derivative="implicit", dt=CONTROL_TIMESTEP):
    if derivative not in _DERIVATIVES:
      raise ValueError(f"derivative={derivative!r}; allowed values: "
                       f"{', '.join(map(repr, _DERIVATIVES))}")
    if not 0 < c_max <= C_MAX:
      raise ValueError(f"c_max={c_max}; allowed values: (0, {C_MAX:.4g}] m/s^2 "
                       "(four rotors at full thrust)")
    self.c_max = float(c_max)
    self.derivative = derivative
    self.dt = float(dt)
    self.omega_max = torch.as_tensor(omega_max, dtype=torch.float64)
    self.p_gains = torch.as_tensor(p_gains, dtype=torch.float64)
    self.d_gains = torch.as_tensor(d_gains, dtype=torch.float64)
    if self.d_gains.shape != (3,) or not bool((self.d_gains >= 0).all()):
      raise ValueError(f"d_gains={tuple(d_gains)!r}; allowed values: three "
                       "gains >= 0 (roll, pitch, yaw)")
    self.inertia = torch.as_tensor(cf.INERTIA)
    self.rotor_map = torch.linalg.inv(torch.as_tensor(cf.ALLOCATION))

  def setpoints(self, action):
    """(c [m/s^2], w_des [rad/s]) of a policy action in [-1, 1]^4 (clipped)."""
    action = action.clamp(-1.0, 1.0)
    thrust = (action[..., :1] + 1) / 2 * self.c_max
    return thrust, action[..., 1:] * self.omega_max.to(action.dtype)

  def torque(self, rates_setpoint, rates, previous_rates=None):
    """Body torque [N m] of eq. 3.1 for measured `rates` [rad/s]; the
    backward difference needs the previous period's `previous_rates`."""
    dtype = rates.dtype
    J, P, D = (b.to(dtype) for b in (self.inertia, self.p_gains, self.d_gains))
    gyroscopic = torch.linalg.cross(rates, J * rates)
    if self.derivative == "implicit":
      return J * P * (rates_setpoint - rates) / (1 + D) + gyroscopic
    derivative = (rates - previous_rates) / self.dt
    return J * P * (rates_setpoint - rates) + gyroscopic - J * D * derivative

  def rotor_thrusts(self, thrust, torque):
    """Rotor thrusts [N] for collective `thrust` c [m/s^2] and body `torque`
    [N m]; saturation keeps c and scales the torque (module docstring)."""
    rotor_map = self.rotor_map.to(torque.dtype)
    collective = (cf.MASS * thrust / 4).expand(*thrust.shape[:-1], 4)
    differential = torque @ rotor_map[:, 1:].T  # rotor thrusts of the torque
    # Largest scale s in [0, 1] with 0 <= collective + s * differential <= max.
    room = torch.where(differential > 0, cf.MAX_ROTOR_THRUST - collective,
                       collective)
    need = differential.abs()
    scale = torch.where(need > 0, room / need.clamp_min(1e-30),
                        torch.ones_like(need))
    scale = scale.amin(dim=-1, keepdim=True).clamp(0.0, 1.0)
    return (collective + scale * differential).clamp(0.0, cf.MAX_ROTOR_THRUST)


class CTBRController(Transform):
  """Maps the policy's ``"action"`` in [-1, 1]^4 to the base env's action.

  Args:
    rate_loop: "control" (the base env's action: rotor thrusts [N]) or
      "physics" (the base env's action: c [m/s^2] and w_des [rad/s]; the base
      env runs `law` at every substep).
    **law_kwargs: for `RateLaw` (c_max, omega_max, p_gains, d_gains,
      derivative, dt); or `law=` a `RateLaw`.

  Reads ``("drone", "body_rates")`` (gyro, rad/s, body frame) of the current
  step, the raw reading. Attributes ``c_max`` and ``omega_max`` hold the maps.
  """

  def __init__(self, rate_loop="control", law=None, **law_kwargs):
    if rate_loop not in _RATE_LOOPS:
      raise ValueError(f"rate_loop={rate_loop!r}; allowed values: "
                       f"{', '.join(map(repr, _RATE_LOOPS))}")
    law = law or RateLaw(**law_kwargs)
    if rate_loop == "physics" and law.derivative != "implicit":
      raise ValueError("rate_loop='physics' needs derivative='implicit'")
    super().__init__(in_keys=[], out_keys=[], in_keys_inv=["action"],
                     out_keys_inv=["action"])
    self.law = law
    self.rate_loop = rate_loop
    self._base_dtype = None  # the base env's action dtype, read from its spec

  c_max = property(lambda self: self.law.c_max)
  omega_max = property(lambda self: self.law.omega_max)
  derivative = property(lambda self: self.law.derivative)

  def setpoints(self, action):
    return self.law.setpoints(action)

  def torque(self, rates_setpoint, rates, previous_rates=None):
    return self.law.torque(rates_setpoint, rates, previous_rates)

  def rotor_thrusts(self, thrust, torque):
    return self.law.rotor_thrusts(thrust, torque)

  # --- TorchRL -----------------------------------------------------------------

  def _inv_call(self, tensordict):
    action = tensordict.get("action")
    rates = tensordict.get(("drone", "body_rates"))
    thrust, rates_setpoint = self.law.setpoints(action.to(rates.dtype))
    if self.rate_loop == "physics":
      base_action = torch.cat([thrust, rates_setpoint], dim=-1)
    else:
      previous = (tensordict.get(PREVIOUS_RATES_KEY)
                  if self.derivative == "backward" else None)
      torque = self.law.torque(rates_setpoint, rates, previous)
      base_action = self.law.rotor_thrusts(thrust, torque)
    tensordict.set("action", base_action.to(self._base_dtype or rates.dtype))
    return tensordict

  def _step(self, tensordict, next_tensordict):
    if self.derivative == "backward":
      next_tensordict.set(PREVIOUS_RATES_KEY,
                          tensordict.get(("drone", "body_rates")).clone())
    return next_tensordict

  def _reset(self, tensordict, tensordict_reset):
    if self.derivative == "backward":
      # The derivative starts at zero: the "previous" rates are the first ones.
      carry_over(tensordict, tensordict_reset, PREVIOUS_RATES_KEY,
                 tensordict_reset.get(("drone", "body_rates")).clone())
    return tensordict_reset

  def transform_action_spec(self, action_spec):
    base = action_spec["action"]
    self._base_dtype = base.dtype
    action_spec["action"] = Bounded(
        low=-1.0, high=1.0, shape=base.shape, dtype=torch.float32,
        device=base.device)
    return action_spec

  def transform_observation_spec(self, observation_spec):
    if self.derivative == "backward":
      rates = observation_spec[("drone", "body_rates")]
      observation_spec[PREVIOUS_RATES_KEY] = Unbounded(
          shape=rates.shape, dtype=rates.dtype, device=rates.device)
    return observation_spec
