"""The swinging gate: a ring on a pendulum bar, free to swing about a fixed hinge.

Geometry in the gate's own frame (the hinge's): the hinge axis is x, the bar
hangs along -z and the ring's centre is BAR_LENGTH below the hinge, the ring in
the y-z plane so that it faces +-x. A hinge angle theta moves the ring centre to
(0, BAR_LENGTH sin(theta), -BAR_LENGTH cos(theta)) relative to the hinge.

Mass sits in the ring (RING_MASS) with a light bar, which makes the swing
period 2 pi sqrt(I / (M g d)) ~ 2.5 s and the top speed from theta0 = pi/2
about 5.3 m/s, as in the thesis.
"""

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

HINGE_POSITION = np.array([2.0, 0.0, 4.5])
"""World position of the hinge [m]; its axis is world x."""
BAR_LENGTH = 1.5
"""Hinge to ring centre [m]."""
RING_DIAMETER = 0.6
"""Diameter of the ring's centre line [m]."""
RING_TUBE_RADIUS = 0.015
"""Radius of the ring's tube [m]: the free opening has radius 0.3 - 0.015 m."""
RING_INNER_RADIUS = RING_DIAMETER / 2 - RING_TUBE_RADIUS
"""Radius of the opening a drone's centre can pass through [m]."""
RING_SEGMENTS = 24
"""Capsules that approximate the torus (MuJoCo has no torus primitive)."""
RING_MASS = 0.25
"""Mass of the ring [kg]."""
BAR_MASS = 0.02
"""Mass of the bar [kg]."""
HINGE_DAMPING = 1e-3
"""Viscous hinge friction [N m s / rad]: a passive force, so no constraint
solve; it lets a swing decay over minutes, not within an 11.7 s episode."""


class SwingingGate(composer.Entity):
  """A ring of RING_DIAMETER hung BAR_LENGTH below a hinge about x.

  Attach it with its frame at HINGE_POSITION. Its geoms collide only with the
  drone (contype 2, conaffinity 1).

  Sensors:
    position          world position of the ring centre [m]
    linear_velocity   world linear velocity of the ring centre [m/s]
    angle             hinge angle theta [rad], 0 = hanging straight down,
                      positive swings the ring towards +y
    angular_velocity  hinge rate d theta / dt [rad/s]
  """

  def _build(self, name="gate"):
    self._mjcf_root = mjcf.RootElement(model=name)
    pendulum = self._mjcf_root.worldbody.add("body", name="pendulum")
    self._pendulum = pendulum
    self._hinge = pendulum.add("joint", name="hinge", type="hinge",
                               axis=[1, 0, 0], damping=HINGE_DAMPING)
    collide = dict(contype=2, conaffinity=1)
    ring_radius = RING_DIAMETER / 2
    bar_end = -(BAR_LENGTH - ring_radius)
    pendulum.add("geom", name="bar", type="capsule", size=[0.01],
                 fromto=[0, 0, 0, 0, 0, bar_end], mass=BAR_MASS,
                 rgba=[0.5, 0.5, 0.5, 1], **collide)
    angles = np.linspace(0, 2 * np.pi, RING_SEGMENTS + 1)
    points = np.stack([np.zeros_like(angles), ring_radius * np.sin(angles),
                       -BAR_LENGTH + ring_radius * np.cos(angles)], axis=1)
    for i in range(RING_SEGMENTS):
      pendulum.add("geom", name=f"ring_{i}", type="capsule",
                   size=[RING_TUBE_RADIUS],
                   fromto=np.concatenate([points[i], points[i + 1]]),
                   mass=RING_MASS / RING_SEGMENTS, rgba=[0.9, 0.5, 0.1, 1],
                   **collide)
    self._centre = pendulum.add("site", name="centre", pos=[0, 0, -BAR_LENGTH],
                                size=[0.01], group=4)
    sensor = self._mjcf_root.sensor
    self._sensors = {
        "position": sensor.add("framepos", name="position", objtype="site",
                               objname=self._centre),
        "linear_velocity": sensor.add("framelinvel", name="linear_velocity",
                                      objtype="site", objname=self._centre),
        "angle": sensor.add("jointpos", name="angle", joint=self._hinge),
        "angular_velocity": sensor.add("jointvel", name="angular_velocity",
                                       joint=self._hinge),
    }

  def _build_observables(self):
    return SwingingGateObservables(self)

  @property
  def mjcf_model(self):
    return self._mjcf_root

  @property
  def pendulum(self):
    """The body that swings: bar and ring."""
    return self._pendulum

  @property
  def hinge(self):
    return self._hinge

  @property
  def sensors(self):
    """Sensor elements by name: position, linear_velocity, angle, angular_velocity."""
    return dict(self._sensors)


class SwingingGateObservables(composer.Observables):
  """The gate's sensor readings, in the units of `SwingingGate`'s docstring."""

  @composer.observable
  def position(self):
    return observable.MJCFFeature("sensordata", self._entity.sensors["position"])

  @composer.observable
  def linear_velocity(self):
    return observable.MJCFFeature("sensordata",
                                  self._entity.sensors["linear_velocity"])

  @composer.observable
  def angle(self):
    return observable.MJCFFeature("sensordata", self._entity.sensors["angle"])

  @composer.observable
  def angular_velocity(self):
    return observable.MJCFFeature("sensordata",
                                  self._entity.sensors["angular_velocity"])
