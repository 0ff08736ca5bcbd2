"""The simulated world: one ``BulletClient`` (DIRECT), one course, one crawler, one camera.

Each ``World`` owns its own physics client, never PyBullet's global state, so
several worlds live side by side in a process and vector envs work in
subprocesses. ``reset`` rebuilds the whole simulation, so every episode starts
from identical solver state (same seed, same episode).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import shutil
import sys
import tempfile

import numpy as np

from ado_gym.config import CameraConfig, SimConfig, VehicleConfig
from ado_gym.errors import AdoGymError
from ado_gym.sim.camera import Camera, Frame
from ado_gym.sim.terrain_body import create_terrain_body, write_texture
from ado_gym.sim.vehicle import RIDE_HEIGHT, TRACK, WHEELBASE, Vehicle
from ado_gym.sim.wheel_terrain import WheelTerrain
from ado_gym.terrain.course import Course


@contextlib.contextmanager
def _quiet_c_output():
    """Silence C-level writes to stdout and stderr (PyBullet's banners) inside the block.

    Python exceptions are unaffected: they are printed after the block exits.
    """
    try:
        fds = [sys.stdout.fileno(), sys.stderr.fileno()]
    except (AttributeError, OSError, ValueError):  # streams replaced, e.g. by pytest
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # drop C-buffered output before restoring the fds
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


class World:
    """A course with the crawler on it.

    Args:
        course: the course to simulate.
        sim: physics and control timing.
        vehicle: drive-train parameters.
        camera: front camera parameters.
        texture_px: texture pixels per terrain sample (camera detail vs. memory).

    Attributes:
        time: simulated time since the last reset, s.
    """

    def __init__(
        self,
        course: Course,
        sim: SimConfig | None = None,
        vehicle: VehicleConfig | None = None,
        camera: CameraConfig | None = None,
        texture_px: int = 4,
    ) -> None:
        with _quiet_c_output():  # PyBullet prints its build banner on import and connect
            import pybullet
            from pybullet_utils.bullet_client import BulletClient

        self.sim_config = sim or SimConfig()
        self.vehicle_config = vehicle or VehicleConfig()
        self.camera_config = camera or CameraConfig()
        self.texture_px = int(texture_px)
        with _quiet_c_output():
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self._texture_dir = tempfile.mkdtemp(prefix="ado-gym-tex-")
        self._closed = False
        self._texture_for: Course | None = None
        self._texture_path = ""
        self.course = course
        self.time = 0.0
        self._sim_time = 0.0
        #: Counts ``reset`` calls: a Bullet state saved before a reset names bodies that are
        #: gone, so ``set_state`` refuses it.
        self.generation = 0
        self.reset()

    # -- lifecycle ------------------------------------------------------------------------

    def reset(
        self,
        course: Course | None = None,
        pose: tuple[float, float, float] | None = None,
        settle_s: float = 0.5,
    ) -> None:
        """Rebuild the simulation, optionally on a new course, and place the vehicle.

        Args:
            course: a new course; default keeps the current one.
            pose: (x, y, yaw) start pose, default the course's start.
            settle_s: seconds simulated with zero command so the suspension settles;
                the clock restarts at 0 afterwards.
        """
        self._check_open()
        if course is not None:
            self.course = course
        c = self.client
        cfg = self.sim_config
        self.generation += 1
        c.resetSimulation()
        c.setGravity(0, 0, -cfg.gravity)
        c.setTimeStep(cfg.physics_dt)
        c.setPhysicsEngineParameter(
            numSolverIterations=cfg.solver_iterations, deterministicOverlappingPairs=1
        )
        if self._texture_for is not self.course:  # painting costs ~0.1 s: once per course
            self._texture_path = write_texture(self.course, self._texture_dir, self.texture_px)
            self._texture_for = self.course
        self.terrain_body = create_terrain_body(c, self.course, self._texture_path)
        x, y, yaw = pose if pose is not None else self.course.start
        z, roll, pitch = self._resting_attitude(x, y, yaw)
        self.vehicle = Vehicle(c, self.vehicle_config, (x, y, z + 0.02), yaw, roll, pitch)
        mass = sum(
            c.getDynamicsInfo(self.vehicle.body, link)[0]
            for link in range(-1, c.getNumJoints(self.vehicle.body))
        )
        self.mass = mass
        self.wheel_terrain = WheelTerrain(
            c,
            self.vehicle,
            self.terrain_body,
            self.course,
            wheel_load=mass * cfg.gravity / 4,
            dt=cfg.physics_dt,
        )
        c.changeDynamics(self.vehicle.body, -1, activationState=c.ACTIVATION_STATE_DISABLE_SLEEPING)
        self.camera = Camera(c, self.vehicle, self.camera_config)
        self.time = 0.0
        self._sim_time = 0.0
        if settle_s > 0:
            self.simulate(settle_s)
        self.time = 0.0
        self._sim_time = 0.0

    def _resting_attitude(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """Chassis height (m), roll and pitch (rad) for resting on the terrain under the wheels.

        Fits a plane through the terrain heights under the four wheels, so the
        vehicle is spawned parallel to a slope instead of nose-first into it.
        """
        cy, sy = np.cos(yaw), np.sin(yaw)
        local = np.array(
            [
                [WHEELBASE / 2, TRACK / 2],
                [WHEELBASE / 2, -TRACK / 2],
                [-WHEELBASE / 2, TRACK / 2],
                [-WHEELBASE / 2, -TRACK / 2],
            ]
        )
        world = np.stack(
            [x + cy * local[:, 0] - sy * local[:, 1], y + sy * local[:, 0] + cy * local[:, 1]],
            axis=1,
        )
        h = self.course.height_at(world)
        # Least-squares plane h = a + b * forward + c * left in the vehicle's frame.
        design = np.column_stack([np.ones(4), local])
        a, b, c = np.linalg.lstsq(design, h, rcond=None)[0]
        pitch = -float(np.arctan(b))  # nose up on an uphill (b > 0) is negative pitch
        roll = float(np.arctan(c * np.cos(pitch)))
        return float(a) + RIDE_HEIGHT / np.cos(pitch), roll, pitch

    def close(self) -> None:
        """Disconnect the physics client and remove temp files; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self.client.disconnect()
        finally:
            shutil.rmtree(self._texture_dir, ignore_errors=True)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten world must not leak a physics server
        try:
            self.close()
        except Exception:
            pass

    def _check_open(self) -> None:
        if self._closed:
            raise AdoGymError("this World is closed; create a new one")

    # -- snapshot -------------------------------------------------------------------------

    def get_state(self) -> dict:
        """Everything the next substeps depend on, in memory: Bullet's own state
        (``saveState`` of this world's client: every body's pose, velocity and joint
        state), the clocks (s), the vehicle's and the soil's state. Valid until the next
        ``reset``; ``release_state`` frees its Bullet copy."""
        self._check_open()
        return {
            "bullet": self.client.saveState(),
            "generation": self.generation,
            "time": self.time,
            "sim_time": self._sim_time,
            "vehicle": self.vehicle.get_state(),
            "wheel_terrain": self.wheel_terrain.get_state(),
        }

    def set_state(self, state: dict) -> None:
        """Back to a ``get_state`` of this world in this episode.

        Raises:
            AdoGymError: the world was reset (or closed) since, or the state was released.
        """
        self._check_open()
        if state.get("generation") != self.generation or state.get("bullet") is None:
            raise AdoGymError(
                "this world state was taken before the last reset (or was released); "
                "take a new snapshot in the current episode"
            )
        self.client.restoreState(stateId=state["bullet"])
        self.time, self._sim_time = state["time"], state["sim_time"]
        self.vehicle.set_state(state["vehicle"])
        self.wheel_terrain.set_state(state["wheel_terrain"])

    def release_state(self, state: dict) -> None:
        """Free a ``get_state``'s Bullet copy (it cannot be restored afterwards)."""
        if state.get("bullet") is not None and not self._closed:
            if state.get("generation") == self.generation:
                self.client.removeState(state["bullet"])
        state["bullet"] = None

    # -- stepping -------------------------------------------------------------------------

    def apply(self, throttle: float, steer: float) -> None:
        """Command the vehicle (both in [-1, 1]; see ``Vehicle.apply``)."""
        self._check_open()
        self.vehicle.apply(throttle, steer)

    def step_physics(self) -> None:
        """One physics substep with the actuator and terrain forces."""
        self.vehicle.pre_step()
        self.wheel_terrain.pre_step()
        self.client.stepSimulation()
        self._sim_time += self.sim_config.physics_dt

    def simulate(self, duration: float) -> int:
        """Advance the world by ``duration`` seconds of simulated time.

        The number of physics substeps follows a time accumulator, so control
        periods that are not a multiple of the physics step average out exactly.

        Returns:
            The number of physics substeps taken.
        """
        self._check_open()
        if not (math.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration must be a finite number >= 0 s, got {duration!r}")
        self.time += duration
        steps = 0
        dt = self.sim_config.physics_dt
        while self._sim_time + 0.5 * dt < self.time:
            self.step_physics()
            steps += 1
        return steps

    # -- readings -------------------------------------------------------------------------

    def state(self) -> np.ndarray:
        """The vehicle's 12-vector (see ``Vehicle.state``)."""
        self._check_open()
        return self.vehicle.state()

    def wheel_classes(self) -> np.ndarray:
        """(4,) terrain class id under each wheel (fl, fr, rl, rr) after the last substep."""
        return self.wheel_terrain.classes.copy()

    def class_under_vehicle(self) -> int:
        """Terrain class id under the chassis centre."""
        return int(self.course.label_at(self.state()[:2]))

    def capture(self) -> Frame:
        """A front-camera RGB-D frame."""
        self._check_open()
        return self.camera.capture(self.time)

    def out_of_map(self, margin: float = 0.1, state: np.ndarray | None = None) -> bool:
        """Whether the chassis centre has left the course grid (shrunk by ``margin`` m).

        ``state``: a reading taken this instant, to spare another query.
        """
        s = self.state() if state is None else state
        return not bool(self.course.contains(s[:2], margin))

    def rolled_over(self, limit: float = 1.2, state: np.ndarray | None = None) -> bool:
        """Whether roll or pitch exceeds ``limit`` rad (``state`` as in ``out_of_map``)."""
        s = self.state() if state is None else state
        return bool(abs(s[3]) > limit or abs(s[4]) > limit)
