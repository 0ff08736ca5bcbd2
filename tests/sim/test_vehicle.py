import numpy as np
import pytest

from ado_gym.errors import AdoGymError
from ado_gym.terrain.courses import make_course, uniform

from .conftest import drive


def test_state_vector_layout(make_world):
    world = make_world(uniform("concrete"))
    s = world.state()
    assert s.shape == (12,) and np.isfinite(s).all()
    x, y, yaw = world.course.start
    assert s[0] == pytest.approx(x, abs=0.05) and s[1] == pytest.approx(y, abs=0.05)
    assert 0.05 < s[2] < 0.15  # resting on the ground at ride height
    assert np.abs(s[3:5]).max() < 0.02 and np.abs(s[6:]).max() < 0.05


def test_drives_forward_on_flat_concrete_and_reaches_a_speed(make_world):
    world = make_world(uniform("concrete"))
    states = drive(world, 1.0, 0.0, 3.0)
    speed = states[-25:, 6].mean()
    assert 1.3 < speed < 2.2, speed
    assert np.abs(states[-25:, 7]).max() < 0.1  # no sideways slide
    assert states[-1, 0] - states[0, 0] > 3.0
    assert abs(states[-1, 1]) < 0.2 and abs(states[-1, 5]) < 0.1  # stays straight


def test_body_frame_velocities_follow_the_heading(make_world):
    course = uniform("concrete")
    world = make_world(course)
    world.reset(pose=(0.0, 0.0, np.pi / 2))  # facing north
    states = drive(world, 0.8, 0.0, 2.0)
    assert states[-1, 6] > 0.8  # forward in the body frame
    assert states[-1, 1] - states[0, 1] > 1.0  # moving +y in the world


def test_positive_steer_turns_left(make_world):
    world = make_world(uniform("concrete"))
    states = drive(world, 0.5, 1.0, 2.0)
    assert states[-10:, 11].mean() > 0.5  # yaw rate about +z
    assert states[-1, 1] > states[0, 1] + 0.3  # started facing +x: ends up north
    right = drive(make_world(uniform("concrete")), 0.5, -1.0, 2.0)
    assert right[-10:, 11].mean() < -0.5


def test_sand_is_clearly_slower_than_concrete(make_world):
    concrete = drive(make_world(uniform("concrete")), 1.0, 0.0, 3.0)[-25:, 6].mean()
    sand = drive(make_world(uniform("sand")), 1.0, 0.0, 3.0)[-25:, 6].mean()
    assert sand < 0.7 * concrete, (sand, concrete)
    # the wheels still spin near full speed: sand slips, it does not just brake the motor
    world = make_world(uniform("sand"))
    drive(world, 1.0, 0.0, 3.0)
    wheel_ground_speed = world.vehicle.wheel_speeds().mean() * 0.06
    assert wheel_ground_speed > 1.3 * world.state()[6]


def test_uphill_slows_the_vehicle(make_world):
    flat = drive(make_world(uniform("concrete")), 1.0, 0.0, 3.0)[-25:, 6].mean()
    world = make_world(uniform("concrete", slope_rad=np.deg2rad(20)))
    hill = drive(world, 1.0, 0.0, 3.0)
    assert hill[-25:, 6].mean() < 0.85 * flat
    assert hill[-1, 4] == pytest.approx(-np.deg2rad(20), abs=0.05)  # nose up = negative pitch
    assert hill[-1, 2] - hill[0, 2] > 0.8  # it really climbed


def test_rock_jolts_the_vehicle(make_world):
    def jolt(cls):
        states = drive(make_world(uniform(cls)), 1.0, 0.0, 3.0)
        return np.abs(states[:, 9:11]).mean()  # mean |roll rate| + |pitch rate| proxy

    assert jolt("rock") > 4.0 * jolt("concrete")


@pytest.mark.parametrize(
    "bad", [(float("nan"), 0.0), (0.0, float("nan")), (1.5, 0.0), (0.0, -1.01), ("fast", 0.0)]
)
def test_invalid_controls_raise(make_world, bad):
    world = make_world(uniform("concrete"))
    with pytest.raises(ValueError, match="must be a finite number in"):
        world.apply(*bad)


def test_same_commands_same_trajectory(make_world):
    course = make_course("testbed")
    a = drive(make_world(course), 0.7, 0.3, 1.5)
    world = make_world(course)
    b = drive(world, 0.7, 0.3, 1.5)
    np.testing.assert_array_equal(a, b)
    world.reset()  # reset rebuilds the simulation: the same episode again
    np.testing.assert_array_equal(drive(world, 0.7, 0.3, 1.5), a)


def test_two_worlds_do_not_share_state(make_world):
    a = make_world(uniform("concrete"))
    b = make_world(uniform("sand"))
    before = b.state()
    drive(a, 1.0, 0.0, 1.0)
    np.testing.assert_array_equal(b.state(), before)
    assert a.client._client != b.client._client
    a.close()
    assert np.isfinite(b.state()).all()  # closing one leaves the other running


def test_close_is_safe_twice_and_use_after_close_raises(make_world):
    world = make_world()
    world.close()
    world.close()
    with pytest.raises(AdoGymError, match="closed"):
        world.state()


def test_simulate_keeps_time_with_a_fractional_substep_count(make_world):
    world = make_world()
    steps = sum(world.simulate(0.02) for _ in range(50))  # 50 Hz control, 240 Hz physics
    assert steps == 240 and world.time == pytest.approx(1.0)
    with pytest.raises(ValueError):
        world.simulate(-1.0)


def test_wheel_classes_follow_the_ground(make_world):
    world = make_world(make_course("testbed"))
    drive(world, 0.0, 0.0, 0.1)
    assert (world.wheel_classes() == world.course.label_at(world.state()[:2])).sum() >= 2
    assert world.class_under_vehicle() == 0  # the testbed starts on concrete


def test_a_world_state_restores_the_soil_and_is_refused_after_a_reset(make_world):
    world = make_world(uniform("sand"))
    drive(world, 1.0, 0.2, 0.5)
    state = world.get_state()
    sinkage = world.wheel_terrain.sinkage.copy()
    assert (sinkage > 0).any()  # sand: the wheels have dug in
    first = drive(world, 1.0, -0.3, 0.3)
    world.set_state(state)
    assert world.time == state["time"]
    np.testing.assert_array_equal(world.wheel_terrain.sinkage, sinkage)
    second = drive(world, 1.0, -0.3, 0.3)
    world.set_state(state)
    np.testing.assert_array_equal(drive(world, 1.0, -0.3, 0.3), second)  # deterministic
    assert np.abs(first[:, :2] - second[:, :2]).max() < 0.01  # and close to the original
    world.reset()
    with pytest.raises(AdoGymError, match="before the last reset"):
        world.set_state(state)
    fresh = world.get_state()
    world.release_state(fresh)
    with pytest.raises(AdoGymError, match="released"):
        world.set_state(fresh)
