"""Per-wheel terrain physics: the class under each wheel sets how that wheel meets the ground.

For every wheel, every physics substep:

- the terrain class under the wheel centre is looked up in the course's label grid; when
  it changed, the wheel link's friction is reset (Bullet multiplies the wheel's friction
  with the ground's 1.0);
- the contact is compliant on soft classes (stiffness = static wheel load / the class's
  ``sinkage_m``), so the wheel sits into the ground under its load;
- on a deformable class (a ``Soil``: sand, stone dust) the wheel also carries a sinkage
  state: Bekker's static sinkage under its load plus the rut a slipping wheel digs
  (``terrain.soil``). The rut, the sinkage beyond the static one, lowers that corner of
  the chassis by the same depth (``Vehicle.sinkage_offset``: the suspension's rest point
  and bump stop move up with it), so a wheel dug in far enough leaves the chassis resting
  on the surface, high-centred in the sand. Bullet's soft contacts cannot carry this
  part: a rolling or spinning wheel keeps meeting fresh contact points at the surface;
- a resistance force opposing the wheel's ground velocity is applied at its contact
  point: Bekker's compaction resistance of the rut on deformable classes, else
  ``c_rr * N``, plus a velocity-dependent ``drag * |v|`` (N: contact normal force of the
  last step, v: wheel-centre velocity).

Together with the motors this is what makes sand slow and strand the crawler; rock's
jolts, wheel lift and high-centring come from the heightfield's boulders.
"""

from __future__ import annotations

import numpy as np

from ado_gym.sim.vehicle import WHEEL_RADIUS
from ado_gym.terrain.classes import TERRAIN_CLASSES
from ado_gym.terrain.course import Course
from ado_gym.terrain.soil import resistance, sinkage_step, static_sinkage

#: Stiffness used for rigid classes (sinkage 0), N/m: about 0.2 mm under load.
RIGID_STIFFNESS = 3.0e4
#: Below this speed (m/s) the resistance direction is faded out to avoid chatter.
V_EPS = 0.05
#: Tyre width of the URDF, m (the contact patch's width b in the soil model).
TYRE_WIDTH = 0.045
#: Resistance cap as a multiple of the wheel's normal load: a sunk wheel pushes soil, but
#: past this the chassis, resting on the surface, carries the load (belly contact).
MAX_RESISTANCE_PER_LOAD = 2.0


class WheelTerrain:
    """Applies the per-class wheel-ground interaction of one vehicle on one course.

    Args:
        client: the world's ``BulletClient``.
        vehicle: the ``Vehicle``.
        terrain_body: body id of the heightfield.
        course: the course (label grid).
        wheel_load: static normal load per wheel, N (sets contact stiffness).

    Attributes:
        classes: (4,) class id under each wheel (fl, fr, rl, rr) after the last substep.
        normal_force: (4,) contact normal force of the last substep, N.
        sinkage: (4,) sinkage of each wheel, m (0 on rigid classes).
    """

    def __init__(
        self, client, vehicle, terrain_body: int, course: Course, wheel_load: float, dt: float
    ) -> None:
        self.client = client
        self.vehicle = vehicle
        self.terrain_body = terrain_body
        self.course = course
        self.wheel_load = wheel_load
        self.dt = dt
        self.diameter = 2.0 * WHEEL_RADIUS
        self.classes = np.full(4, -1, dtype=np.int64)
        self.normal_force = np.zeros(4)
        self.sinkage = np.zeros(4)
        self._link_slot = {link: i for i, link in enumerate(vehicle.wheel_links)}
        self.c_rr = np.array([c.rolling_resistance for c in TERRAIN_CLASSES])
        self.drag = np.array([c.drag for c in TERRAIN_CLASSES])
        self.soils = [c.soil for c in TERRAIN_CLASSES]
        #: (N_CLASSES,) Bekker's sinkage under the static wheel load, m (0: firm ground)
        self.rest = np.array(
            [
                0.0
                if s is None
                else float(static_sinkage(s, wheel_load, TYRE_WIDTH, self.diameter))
                for s in self.soils
            ]
        )
        self.soil_of = np.array([-1 if s is None else i for i, s in enumerate(self.soils)])

    def get_state(self) -> dict:
        """The per-wheel state carried between substeps (copies): class ids (4,), contact
        normal forces (4,) N and sinkages (4,) m."""
        return {
            "classes": self.classes.copy(),
            "normal_force": self.normal_force.copy(),
            "sinkage": self.sinkage.copy(),
        }

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading, after the Bullet state was restored: the wheel
        materials of those classes are set again (Bullet's state does not hold them)."""
        self.normal_force = state["normal_force"].copy()
        self.sinkage = state["sinkage"].copy()
        self.classes = state["classes"].copy()
        for slot in np.nonzero(self.classes >= 0)[0]:
            self._set_class(int(slot), int(self.classes[slot]))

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

    def _soil_update(
        self, under: np.ndarray, quats: np.ndarray, velocities: np.ndarray, normal: np.ndarray
    ) -> np.ndarray:
        """Advance each wheel's sinkage on its class (0 on rigid ground); (4,) soil
        resistance of each wheel, N (NaN on rigid ground).

        Args:
            under: (4,) class ids. quats: (4, 4) wheel link orientations, PyBullet
                (x, y, z, w). velocities: (4, 3) wheel-centre velocities, world frame, m/s.
            normal: (4,) contact normal forces, N.
        """
        rim = self.vehicle.wheel_omega * (self.diameter / 2.0)
        along = np.einsum("ij,ij->i", velocities, wheel_headings(quats))
        soil_resistance = np.full(4, np.nan)
        self.sinkage[self.soil_of[under] < 0] = 0.0
        for class_id in np.unique(under):  # the wheels on one soil at a time (usually one)
            soil = self.soils[class_id]
            if soil is None:
                continue
            on = under == class_id
            rest = self.rest[class_id]
            self.sinkage[on] = sinkage_step(
                soil, self.sinkage[on], rest, rim[on], along[on], self.dt
            )
            soil_resistance[on] = np.minimum(
                resistance(soil, self.sinkage[on], rest, TYRE_WIDTH),
                MAX_RESISTANCE_PER_LOAD * normal[on],
            )
        return soil_resistance

    def pre_step(self) -> None:
        """Update wheel materials and apply resistance forces for the next substep."""
        client, body = self.client, self.vehicle.body
        links = client.getLinkStates(body, self.vehicle.wheel_links, computeLinkVelocity=1)
        centres = np.array([s[0] for s in links])
        quats = np.array([s[1] for s in links])
        velocities = np.array([s[6] for s in links])
        under = self.course.label_at(centres[:, :2])

        normal = np.zeros(4)
        contact_at = centres.copy()
        contact_at[:, 2] -= 0.06
        for c in client.getContactPoints(bodyA=body, bodyB=self.terrain_body):
            slot = self._link_slot.get(c[3])
            if slot is not None:
                normal[slot] += c[9]
                contact_at[slot] = c[6]
        self.normal_force = normal
        for slot in np.nonzero(under != self.classes)[0]:
            self._set_class(int(slot), int(under[slot]))
        soil_resistance = self._soil_update(under, quats, velocities, normal)
        self.vehicle.set_sinkage_offset(np.maximum(self.sinkage - self.rest[under], 0.0))

        speed = np.linalg.norm(velocities, axis=1)
        direction = velocities / np.maximum(speed, V_EPS)[:, None]
        resist = np.where(np.isnan(soil_resistance), self.c_rr[under] * normal, soil_resistance)
        magnitude = (resist + self.drag[under] * speed) * (normal > 0)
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


def wheel_headings(quats: np.ndarray) -> np.ndarray:
    """(N, 3) unit rolling directions of wheels from their (N, 4) link orientations.

    The wheel spins about its link's y axis (the URDF's joint axis), so its rolling
    direction is ``y x z_world`` in the ground plane; PyBullet quaternions are (x, y, z, w).
    """
    x, y, z, w = (quats[:, i] for i in range(4))
    axis = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=1)
    heading = np.stack([axis[:, 1], -axis[:, 0], np.zeros(len(quats))], axis=1)
    return heading / np.maximum(np.linalg.norm(heading, axis=1, keepdims=True), 1e-9)
