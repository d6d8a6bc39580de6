"""The Crazyflie 2 quadrotor: its physical constants and its composer entity.

Every module that needs the drone's numbers (the CTBR controller, the tests)
reads them from here, so the model and the maths cannot drift apart.

Rotor numbering and the rotor map follow the thesis (figure 1.7, eq. 1.39-1.40),
X configuration, body frame x forward, y left, z up:

    rotor 1 (+x, +y)   rotor 2 (+x, -y)   rotor 3 (-x, -y)   rotor 4 (-x, +y)

    m c  = f1 + f2 + f3 + f4
    tau  = ( s l (f1 - f2 - f3 + f4),        s = sqrt(2) / 2
             s l (-f1 - f2 + f3 + f4),
             k   (f1 - f2 + f3 - f4) )
"""

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

MASS = 0.027
"""Total mass [kg]."""
INERTIA = np.array([2.3951e-5, 2.3951e-5, 3.2347e-5])
"""Principal moments of inertia about the body axes [kg m^2]."""
ARM_LENGTH = 0.046
"""Distance from the centre of mass to each rotor axis [m]."""
MAX_ROTOR_THRUST = 0.15
"""Upper limit of one rotor's thrust [N]; the lower limit is 0."""
YAW_COEFFICIENT = 0.006
"""Yaw reaction torque per newton of rotor thrust, k [N m / N]."""
GRAVITY = 9.81
"""Magnitude of gravitational acceleration [m/s^2]; the world's is (0, 0, -GRAVITY)."""
COLLISION_RADIUS = 0.08
"""Radius of the collision sphere [m]: the thesis's safety margin. The frame with
its propellers spans 0.046 + 0.023 = 0.069 m from the centre; 0.08 m adds about
1 cm, so a near miss in simulation is still a miss for the real drone."""

HOVER_ROTOR_THRUST = MASS * GRAVITY / 4
"""Per-rotor thrust that balances gravity when level [N]."""

_S = np.sqrt(2.0) / 2.0
ROTOR_POSITIONS = ARM_LENGTH * np.array(
    [[_S, _S, 0.0], [_S, -_S, 0.0], [-_S, -_S, 0.0], [-_S, _S, 0.0]])
"""Rotor hub positions in the body frame [m], rotors 1-4."""
ROTOR_YAW_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])
"""Sign of each rotor's reaction torque about body z (eq. 1.40)."""

ALLOCATION = np.vstack([
    np.ones(4),
    _S * ARM_LENGTH * np.array([1.0, -1.0, -1.0, 1.0]),
    _S * ARM_LENGTH * np.array([-1.0, -1.0, 1.0, 1.0]),
    YAW_COEFFICIENT * ROTOR_YAW_SIGNS,
])
"""Rotor map (eq. 1.39-1.40): (total thrust [N], body torque [N m]) = ALLOCATION @ f."""


class Crazyflie(composer.Entity):
  """A Crazyflie 2 rigid body driven by four rotor thrusts.

  Actuators: four motors ``rotor_1`` .. ``rotor_4``, control = rotor thrust in
  newtons in [0, MAX_ROTOR_THRUST], applied along body z at the rotor hub, with
  a reaction torque of ``ROTOR_YAW_SIGNS[i] * YAW_COEFFICIENT`` N m per newton
  about body z.

  Sensors (at the ``imu`` site, the centre of mass, axes = body axes):
    position         world-frame position [m]
    quaternion       world-from-body orientation, w x y z
    linear_velocity  world-frame linear velocity [m/s]
    body_rates       gyro: angular velocity in the body frame [rad/s]

  Collision: one sphere of COLLISION_RADIUS that touches only the gate
  (contype 1, conaffinity 2); the frame and propellers are visual only.
  """

  def _build(self, name="crazyflie"):
    self._mjcf_root = mjcf.RootElement(model=name)
    body = self._mjcf_root.worldbody.add("body", name="body")
    self._body = body
    body.add("inertial", pos=[0, 0, 0], mass=MASS, diaginertia=INERTIA)
    self._imu = body.add("site", name="imu", size=[0.005], group=4)

    visual = dict(contype=0, conaffinity=0, group=1, mass=0)
    body.add("geom", name="frame", type="box", size=[0.015, 0.015, 0.005],
             rgba=[0.2, 0.2, 0.2, 1], **visual)
    self._rotor_sites = []
    self._actuators = []
    for i, (position, sign) in enumerate(
        zip(ROTOR_POSITIONS, ROTOR_YAW_SIGNS), start=1):
      body.add("geom", name=f"arm_{i}", type="capsule", size=[0.003],
               fromto=[0, 0, 0, *position], rgba=[0.2, 0.2, 0.2, 1], **visual)
      body.add("geom", name=f"propeller_{i}", type="cylinder",
               size=[0.023, 0.002], pos=position + [0, 0, 0.01],
               rgba=[0.8, 0.2, 0.2, 0.6] if i <= 2 else [0.2, 0.2, 0.8, 0.6],
               **visual)
      site = body.add("site", name=f"rotor_{i}", pos=position, size=[0.005],
                      group=4)
      self._rotor_sites.append(site)
      self._actuators.append(self._mjcf_root.actuator.add(
          "motor", name=f"rotor_{i}", site=site,
          gear=[0, 0, 1, 0, 0, sign * YAW_COEFFICIENT],
          ctrllimited=True, ctrlrange=[0.0, MAX_ROTOR_THRUST]))
    self._collision = body.add(
        "geom", name="collision", type="sphere", size=[COLLISION_RADIUS],
        contype=1, conaffinity=2, mass=0, group=3, rgba=[1, 1, 1, 0.1])

    sensor = self._mjcf_root.sensor
    self._sensors = {
        "position": sensor.add("framepos", name="position", objtype="site",
                               objname=self._imu),
        "quaternion": sensor.add("framequat", name="quaternion",
                                 objtype="site", objname=self._imu),
        "linear_velocity": sensor.add("framelinvel", name="linear_velocity",
                                      objtype="site", objname=self._imu),
        "body_rates": sensor.add("gyro", name="body_rates", site=self._imu),
    }

  def _build_observables(self):
    return CrazyflieObservables(self)

  @property
  def mjcf_model(self):
    return self._mjcf_root

  @property
  def body(self):
    """The rigid body that carries mass, rotors and sensors."""
    return self._body

  @property
  def actuators(self):
    """The four rotor-thrust motors, rotors 1-4 [N]."""
    return tuple(self._actuators)

  @property
  def collision_geom(self):
    """The collision sphere, the only geom of the drone that touches anything."""
    return self._collision

  @property
  def sensors(self):
    """Sensor elements by name: position, quaternion, linear_velocity, body_rates."""
    return dict(self._sensors)


class CrazyflieObservables(composer.Observables):
  """The drone's sensor readings, in the units of `Crazyflie`'s docstring."""

  @composer.observable
  def position(self):
    return observable.MJCFFeature("sensordata", self._entity.sensors["position"])

  @composer.observable
  def quaternion(self):
    return observable.MJCFFeature("sensordata",
                                  self._entity.sensors["quaternion"])

  @composer.observable
  def linear_velocity(self):
    return observable.MJCFFeature("sensordata",
                                  self._entity.sensors["linear_velocity"])

  @composer.observable
  def body_rates(self):
    return observable.MJCFFeature("sensordata",
                                  self._entity.sensors["body_rates"])
