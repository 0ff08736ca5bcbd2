"""The 1/10-scale crawler: URDF loading, actuation, suspension and state.

Actuation happens once per physics substep (``pre_step``), because the motor and
spring models are explicit forces that Bullet forgets after each step:

- wheels: DC motors behind a gearbox, ``tau = stall * (V - omega / free)`` clipped to
  +-stall (N m), with the voltage fraction ``V`` set by a speed-controlling ESC: the
  throttle is a speed command (a fraction of the free speed) and
  ``V = clip(throttle + gain * (throttle - omega / free), -1, 1)``, so below the
  commanded speed the motor has its full voltage and torque, as on a crawler's ESC.
  At full throttle that is the plain DC motor; load shows up as speed loss once the
  voltage saturates;
- suspension: spring + damper + preload on each prismatic corner joint;
- steering: position-controlled knuckles with Ackermann geometry.

PyBullet quaternions are (x, y, z, w).
"""

from __future__ import annotations

import math
import os

import numpy as np

from ado_gym.config import VehicleConfig

URDF_PATH = os.path.join(os.path.dirname(__file__), "assets", "crawler.urdf")
CORNERS = ("fl", "fr", "rl", "rr")
#: Geometry of the URDF (m), used by models that need the wheel layout.
WHEELBASE = 0.32
TRACK = 0.25
WHEEL_RADIUS = 0.06
#: Nominal ride height: chassis origin above the ground at rest on flat ground, m.
RIDE_HEIGHT = 0.092


def body_rotation(quat_xyzw: tuple[float, float, float, float], client) -> np.ndarray:
    """3 x 3 rotation matrix (body -> world) from a PyBullet (x, y, z, w) quaternion."""
    return np.asarray(client.getMatrixFromQuaternion(quat_xyzw), dtype=np.float64).reshape(3, 3)


class Vehicle:
    """The crawler inside one ``BulletClient``.

    Args:
        client: the world's ``BulletClient``.
        config: drive-train parameters.
        position: initial chassis position (x, y, z), world frame, m.
        yaw, roll, pitch: initial attitude (ZYX Euler), rad.
    """

    def __init__(
        self,
        client,
        config: VehicleConfig,
        position,
        yaw: float,
        roll: float = 0.0,
        pitch: float = 0.0,
    ) -> None:
        self.client = client
        self.config = config
        quat = client.getQuaternionFromEuler([roll, pitch, yaw])
        self.body = client.loadURDF(
            URDF_PATH,
            basePosition=list(position),
            baseOrientation=quat,
            flags=client.URDF_USE_INERTIA_FROM_FILE,
        )
        joints = {}
        for j in range(client.getNumJoints(self.body)):
            joints[client.getJointInfo(self.body, j)[1].decode()] = j
        self.wheel_joints = [joints[f"wheel_{c}"] for c in CORNERS]
        self.susp_joints = [joints[f"susp_{c}"] for c in CORNERS]
        self.steer_joints = [joints["steer_fl"], joints["steer_fr"]]
        # In PyBullet a joint's child link has the joint's index.
        self.wheel_links = list(self.wheel_joints)
        self._driven = self.wheel_joints + self.susp_joints
        # Free the default velocity motors so explicit torques act alone.
        client.setJointMotorControlArray(
            self.body, self._driven, client.VELOCITY_CONTROL, forces=[0.0] * len(self._driven)
        )
        for link in range(-1, client.getNumJoints(self.body)):
            client.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0)
        self.throttle = 0.0
        self.steer = 0.0
        #: (4,) wheel speeds read at the last ``pre_step``, rad/s (fl, fr, rl, rr)
        self.wheel_omega = np.zeros(4)
        #: (4,) depth of each wheel's rut, m: the corner's rest point and bump stop move up
        #: by it (``set_sinkage_offset``)
        self.sinkage_offset = np.zeros(4)
        # (droop, bump) travel of each corner, m; Bullet applies a changed limit only when
        # both ends are given
        self._travel = [client.getJointInfo(self.body, j)[8:10] for j in self.susp_joints]
        self._stop_offset = np.zeros(4)
        self.apply(0.0, 0.0)

    # -- commands -------------------------------------------------------------------------

    def apply(self, throttle: float, steer: float) -> None:
        """Set the command held until the next call.

        Args:
            throttle: speed command in [-1, 1], a fraction of the wheels' free speed
                (negative drives backwards); the ESC holds it with up to full torque.
            steer: bicycle steering fraction in [-1, 1]; positive turns left (CCW).

        Raises:
            ValueError: a value is NaN or outside [-1, 1].
        """
        for name, value in (("throttle", throttle), ("steer", steer)):
            if not (
                isinstance(value, (int, float, np.floating, np.integer))
                and math.isfinite(value)
                and -1.0 <= value <= 1.0
            ):
                raise ValueError(f"{name} must be a finite number in [-1, 1], got {value!r}")
        self.throttle, self.steer = float(throttle), float(steer)
        left, right = self.ackermann(self.steer * self.config.max_steer)
        self.client.setJointMotorControlArray(
            self.body,
            self.steer_joints,
            self.client.POSITION_CONTROL,
            targetPositions=[left, right],
            forces=[self.config.steer_force] * 2,
            positionGains=[0.3, 0.3],
        )

    @staticmethod
    def ackermann(delta: float) -> tuple[float, float]:
        """Left and right front-wheel angles (rad) for a bicycle steering angle ``delta``."""
        t = math.tan(delta)
        if abs(t) < 1e-9:
            return 0.0, 0.0
        left = math.atan(WHEELBASE * t / (WHEELBASE - 0.5 * TRACK * t))
        right = math.atan(WHEELBASE * t / (WHEELBASE + 0.5 * TRACK * t))
        return left, right

    def pre_step(self) -> None:
        """Motor torques and suspension forces for the coming physics substep."""
        cfg = self.config
        states = self.client.getJointStates(self.body, self._driven)
        omega = np.array([s[1] for s in states[:4]])
        q = np.array([s[0] for s in states[4:]])
        qdot = np.array([s[1] for s in states[4:]])
        self.wheel_omega = omega
        ratio = omega / cfg.free_speed
        voltage = np.clip(self.throttle + cfg.esc_gain * (self.throttle - ratio), -1.0, 1.0)
        torque = np.clip(cfg.stall_torque * (voltage - ratio), -cfg.stall_torque, cfg.stall_torque)
        # q > 0: wheel pushed up into the chassis (compression); the spring pushes it back.
        # A wheel sunk into a rut sits that much higher relative to the chassis.
        spring = (
            -(cfg.spring_preload + cfg.spring_k * (q - self.sinkage_offset)) - cfg.spring_c * qdot
        )
        self.client.setJointMotorControlArray(
            self.body,
            self._driven,
            self.client.TORQUE_CONTROL,
            forces=list(torque) + list(spring),
        )

    def set_sinkage_offset(self, offset: np.ndarray) -> None:
        """Lower each corner by its wheel's rut depth (4,), m (``sim.wheel_terrain``).

        The wheel keeps its rigid contact with the heightfield; the chassis comes down
        around it, as it does around a wheel sunk into soil. Offsets that moved by more
        than a millimetre also move that corner's bump stop.
        """
        offset = np.asarray(offset, dtype=np.float64)
        moved = np.abs(offset - self._stop_offset) > 1e-3
        for slot in np.nonzero(moved)[0]:
            droop, bump = self._travel[slot]
            self.client.changeDynamics(
                self.body,
                self.susp_joints[slot],
                jointLowerLimit=droop + offset[slot],
                jointUpperLimit=bump + offset[slot],
            )
            self._stop_offset[slot] = offset[slot]
        self.sinkage_offset = offset

    # -- snapshot -------------------------------------------------------------------------

    def get_state(self) -> dict:
        """What this object keeps between substeps that Bullet's ``saveState`` does not:
        the held command, the last wheel speeds (4,) rad/s and the rut offsets (4,) m of
        the rest points and bump stops (copies)."""
        return {
            "throttle": self.throttle,
            "steer": self.steer,
            "wheel_omega": self.wheel_omega.copy(),
            "sinkage_offset": self.sinkage_offset.copy(),
            "stop_offset": self._stop_offset.copy(),
        }

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` reading, after the Bullet state was restored.

        Bullet's state holds positions and velocities but not motor targets or changed
        joint limits, so the steering targets and every corner's bump stop are set again.
        """
        self.wheel_omega = state["wheel_omega"].copy()
        self.sinkage_offset = state["sinkage_offset"].copy()
        self._stop_offset = state["stop_offset"].copy()
        for slot, (droop, bump) in enumerate(self._travel):
            self.client.changeDynamics(
                self.body,
                self.susp_joints[slot],
                jointLowerLimit=droop + self._stop_offset[slot],
                jointUpperLimit=bump + self._stop_offset[slot],
            )
        self.apply(state["throttle"], state["steer"])

    # -- readings -------------------------------------------------------------------------

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Chassis position (3,) m and rotation matrix (3, 3) body -> world."""
        pos, quat = self.client.getBasePositionAndOrientation(self.body)
        return np.asarray(pos), body_rotation(quat, self.client)

    def state(self) -> np.ndarray:
        """The 12-vector ``x y z roll pitch yaw vx vy vz wx wy wz``.

        Position and ZYX Euler angles in the world frame (m, rad); linear (m/s)
        and angular (rad/s) velocities in the body frame.
        """
        pos, quat = self.client.getBasePositionAndOrientation(self.body)
        rpy = self.client.getEulerFromQuaternion(quat)
        lin, ang = self.client.getBaseVelocity(self.body)
        rot = body_rotation(quat, self.client)
        return np.concatenate([pos, rpy, rot.T @ np.asarray(lin), rot.T @ np.asarray(ang)])

    def wheel_speeds(self) -> np.ndarray:
        """(4,) wheel angular speeds, rad/s, order fl, fr, rl, rr."""
        return np.array([s[1] for s in self.client.getJointStates(self.body, self.wheel_joints)])
