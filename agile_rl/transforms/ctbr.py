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
    ``("controller", "previous_body_rates")``. Its closed loop has a pole at
    z = -D (the product of the roots of z^2 - (1 - dt P - D) z - D), so SPEC's
    D = 1 oscillates with growing amplitude at any sampling rate; use it with
    D < 1.
The rate loop runs once per control step (60 Hz), as the thesis's policy
step, with the rotor thrusts held over the physics substeps.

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
PREVIOUS_RATES_KEY = ("controller", "previous_body_rates")
_DERIVATIVES = ("implicit", "backward")


class CTBRController(Transform):
  """Maps the policy's ``"action"`` in [-1, 1]^4 to the base env's rotor thrusts [N].

  Args:
    c_max: collective thrust [m/s^2] at a0 = 1 (a0 = -1 is zero thrust).
    omega_max: (roll, pitch, yaw) rate setpoints [rad/s] at a = 1.
    p_gains, d_gains: diagonal gains P [1/s] and D [-] of eq. 3.1.
    derivative: "implicit" or "backward", see the module docstring.
    dt: control period [s] for the backward difference.

  Reads ``("drone", "body_rates")`` (gyro, rad/s, body frame) of the current
  step, the raw reading. Attributes ``c_max`` and ``omega_max`` hold the maps.
  """

  def __init__(self, c_max=C_MAX, omega_max=OMEGA_MAX, p_gains=P_GAINS,
               d_gains=D_GAINS, derivative="implicit", dt=CONTROL_TIMESTEP):
    if derivative not in _DERIVATIVES:
      raise ValueError(f"derivative={derivative!r}; allowed values: "
                       f"{', '.join(map(repr, _DERIVATIVES))}")
    if not 0 < c_max <= C_MAX:
      raise ValueError(f"c_max={c_max}; allowed values: (0, {C_MAX:.4g}] m/s^2 "
                       "(four rotors at full thrust)")
    super().__init__(in_keys=[], out_keys=[], in_keys_inv=["action"],
                     out_keys_inv=["action"])
    self.c_max = float(c_max)
    self.derivative = derivative
    self.dt = float(dt)
    self._base_dtype = None  # the base env's action dtype, read from its spec
    self.register_buffer("omega_max", torch.as_tensor(omega_max, dtype=torch.float64))
    self.register_buffer("p_gains", torch.as_tensor(p_gains, dtype=torch.float64))
    self.register_buffer("d_gains", torch.as_tensor(d_gains, dtype=torch.float64))
    self.register_buffer("inertia", torch.as_tensor(cf.INERTIA))
    allocation = torch.as_tensor(cf.ALLOCATION)
    self.register_buffer("allocation", allocation)
    self.register_buffer("rotor_map", torch.linalg.inv(allocation))

  # --- the control law, usable on plain tensors ----------------------------

  def setpoints(self, action):
    """(c [m/s^2], w_des [rad/s]) of a policy action in [-1, 1]^4 (clipped)."""
    action = action.clamp(-1.0, 1.0)
    thrust = (action[..., :1] + 1) / 2 * self.c_max
    return thrust, action[..., 1:] * self.omega_max.to(action.dtype)

  def torque(self, rates_setpoint, rates, previous_rates=None):
    """Body torque [N m] of eq. 3.1 for measured `rates` [rad/s]; the
    backward difference needs the previous control step's `previous_rates`."""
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

  # --- TorchRL -----------------------------------------------------------------

  def _inv_call(self, tensordict):
    action = tensordict.get("action")
    rates = tensordict.get(("drone", "body_rates"))
    thrust, rates_setpoint = self.setpoints(action.to(rates.dtype))
    previous = (tensordict.get(PREVIOUS_RATES_KEY)
                if self.derivative == "backward" else None)
    torque = self.torque(rates_setpoint, rates, previous)
    tensordict.set("action", self.rotor_thrusts(thrust, torque).to(
        self._base_dtype or rates.dtype))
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
