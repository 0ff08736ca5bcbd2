import numpy as np
import pytest

from ado_gym.dynamics.library import load_library
from ado_gym.planning.closed_loop import ClosedLoop
from ado_gym.planning.mppi import MPPIConfig
from ado_gym.planning.path import ReferencePath
from ado_gym.sim.world import World
from ado_gym.terrain.courses import make_course


def test_m1_drives_the_flat_course_to_the_goal():
    course = make_course("flat")
    with World(course) as world:
        loop = ClosedLoop(world, load_library(), MPPIConfig.fast())
        loop.reset(0)
        while world.time < 40.0 and not loop.reached_goal():
            loop.cycle(0)
            assert not world.rolled_over() and not world.out_of_map()
        assert loop.reached_goal(), f"stopped at {loop.update_track()} after {world.time:.1f} s"
        assert world.time < 30.0


def test_latency_delays_the_command_and_stretches_long_cycles():
    course = make_course("flat")
    with World(course) as world:
        loop = ClosedLoop(world, load_library(), MPPIConfig.fast())
        loop.reset(0)
        c = loop.cycle(0, latency=0.005)
        assert c.duration_s == pytest.approx(0.02) and world.time == pytest.approx(0.02)
        c = loop.cycle(0, latency=0.035)  # longer than the 20 ms period
        assert c.duration_s == pytest.approx(0.035)
        assert world.time == pytest.approx(0.055)
        with pytest.raises(ValueError, match="model index"):
            loop.cycle(3)
        # a planner stepping the horizon at another rate than the models is refused
        with pytest.raises(ValueError, match=r"model M1 steps 0.15 s but MPPIConfig.model_dt"):
            ClosedLoop(world, load_library(), MPPIConfig.fast(model_dt=0.1))


def test_the_throttle_cap_is_the_cycles_and_the_track_moves_only_when_updated():
    course = make_course("flat")
    with World(course) as world:
        loop = ClosedLoop(world, load_library(), MPPIConfig.fast())
        loop.reset(0)
        capped = [loop.cycle(0, throttle_max=0.3).control[0] for _ in range(25)]
        assert max(capped) <= 0.3 + 1e-6
        # a cap is one call's argument: the next cycle without one plans at full throttle
        free = [loop.cycle(0).control[0] for _ in range(25)]
        assert max(free) > 0.5
        tracked = loop.get_state()["s"]
        for _ in range(10):
            loop.world.simulate(loop.sim.control_period)
        assert loop.get_state()["s"] == tracked  # driving alone does not move the track
        track = loop.update_track()
        assert track.progress > tracked and loop.get_state()["s"] == track.progress
        assert abs(track.cross_track) < 0.5


def test_reference_path_projection():
    path = ReferencePath(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]))
    s, d, t = path.project(np.array([[1.0, 0.5], [2.5, 1.0], [3.0, 3.0]]))
    np.testing.assert_allclose(s, [1.0, 3.0, 4.0])
    np.testing.assert_allclose(d, [0.5, -0.5, -np.hypot(1, 1)])  # left of the path is positive
    np.testing.assert_allclose(t, [0.0, np.pi / 2, np.pi / 2])
    assert path.length == pytest.approx(4.0)
    np.testing.assert_allclose(path.point_at(3.0), [2.0, 1.0])
    with pytest.raises(ValueError):
        ReferencePath(np.zeros((1, 2)))


@pytest.mark.parametrize("name", ["testbed", "causeway"])
def test_path_field_agrees_with_the_exact_projection(name):
    import torch

    from ado_gym.planning.path import PathField

    course = make_course(name)
    path = ReferencePath(course.waypoints)
    field = PathField(path, course.extent)
    rng = np.random.default_rng(0)
    along = np.array([path.point_at(s) for s in rng.uniform(0, path.length, 2000)])
    pts = along + rng.normal(0.0, 0.4, (2000, 2))  # within about 1 m of the path
    progress, cross, tangent = path.project(pts)
    dist, s, cos_t, sin_t = field.sample(torch.tensor(pts, dtype=torch.float32)).numpy().T
    # bilinear on a 0.1 m grid: errors of about a centimetre, larger only near corners
    assert np.percentile(np.abs(dist - np.abs(cross)), 95) < 0.03
    assert np.percentile(np.abs(s - progress), 95) < 0.05
    heading_err = np.abs(np.angle(np.exp(1j * (np.arctan2(sin_t, cos_t) - tangent))))
    assert np.percentile(heading_err, 95) < 0.2
