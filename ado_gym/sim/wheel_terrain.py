"""Per-wheel terrain physics: the class under each wheel sets how that wheel meets the ground.

For every wheel, every physics substep:

- the terrain class under the wheel centre is looked up in the course's label grid;
- when it changed, the wheel link's friction and contact compliance are reset
  (Bullet multiplies the wheel's friction with the ground's 1.0; a soft
  contact stiffness lets the wheel sink ``sinkage_m`` under its static load);
- a resistance force ``(c_rr * N + drag * |v|)`` opposing the wheel's ground
  velocity is applied at its contact point (N: contact normal force of the
  last step, v: wheel-centre velocity).

Together with the torque-limited motors this is what makes sand slow and slip
the crawler; rock's jolts come from the heightfield's geometric roughness.
"""

from __future__ import annotations

import numpy as np

from ado_gym.terrain.classes import TERRAIN_CLASSES
from ado_gym.terrain.course import Course

#: Stiffness used for rigid classes (sinkage 0), N/m: about 0.2 mm under load.
RIGID_STIFFNESS = 3.0e4
#: Below this speed (m/s) the resistance direction is faded out to avoid chatter.
V_EPS = 0.05


class WheelTerrain:
    """Applies the per-class wheel-ground interaction of one vehicle on one course.

    Args:
        client: the world's ``BulletClient``.
        vehicle: the ``Vehicle``.
        terrain_body: body id of the heightfield.
        course: the course (label grid).
        wheel_load: static normal load per wheel, N (sets contact stiffness).
    """

    def __init__(
        self, client, vehicle, terrain_body: int, course: Course, wheel_load: float
    ) -> None:
        self.client = client
        self.vehicle = vehicle
        self.terrain_body = terrain_body
        self.course = course
        self.wheel_load = wheel_load
        self.classes = np.full(4, -1, dtype=np.int64)
        self.normal_force = np.zeros(4)
        self._link_slot = {link: i for i, link in enumerate(vehicle.wheel_links)}
        self.c_rr = np.array([c.rolling_resistance for c in TERRAIN_CLASSES])
        self.drag = np.array([c.drag for c in TERRAIN_CLASSES])

    def _set_class(self, slot: int, class_id: int) -> None:
        cls = TERRAIN_CLASSES[class_id]
        mass_per_wheel = self.wheel_load / 9.81
        if cls.sinkage_m > 0:
            stiffness = self.wheel_load / cls.sinkage_m
        else:
            stiffness = RIGID_STIFFNESS
        damping = 2.0 * np.sqrt(stiffness * mass_per_wheel)  # about critical
        self.client.changeDynamics(
            self.vehicle.body,
            self.vehicle.wheel_links[slot],
            lateralFriction=cls.lateral_friction,
            rollingFriction=0.0,
            spinningFriction=0.0,
            contactStiffness=float(stiffness),
            contactDamping=float(damping),
        )
        self.classes[slot] = class_id

    def pre_step(self) -> None:
        """Update wheel materials and apply resistance forces for the next substep."""
        client, body = self.client, self.vehicle.body
        links = client.getLinkStates(body, self.vehicle.wheel_links, computeLinkVelocity=1)
        centres = np.array([s[0] for s in links])
        velocities = np.array([s[6] for s in links])
        under = self.course.label_at(centres[:, :2])
        for slot in np.nonzero(under != self.classes)[0]:
            self._set_class(int(slot), int(under[slot]))

        normal = np.zeros(4)
        contact_at = centres.copy()
        contact_at[:, 2] -= 0.06
        for c in client.getContactPoints(bodyA=body, bodyB=self.terrain_body):
            slot = self._link_slot.get(c[3])
            if slot is not None:
                normal[slot] += c[9]
                contact_at[slot] = c[6]
        self.normal_force = normal
        speed = np.linalg.norm(velocities, axis=1)
        direction = velocities / np.maximum(speed, V_EPS)[:, None]
        magnitude = self.c_rr[under] * normal + self.drag[under] * speed * (normal > 0)
        force = -magnitude[:, None] * direction
        for slot in range(4):
            if normal[slot] > 0:
                client.applyExternalForce(
                    body,
                    self.vehicle.wheel_links[slot],
                    force[slot].tolist(),
                    contact_at[slot].tolist(),
                    client.WORLD_FRAME,
                )
