"""The simulated arm: the wrist wrench's frame and sign, IK and the home pose."""

from __future__ import annotations

import numpy as np

from neurovla_host.robot_sim import (
    HOME_TCP_POSITION,
    HOME_TCP_ROTATION,
    ArmSim,
    Scene,
)
from neurovla_host.rotations import matrix_to_axis_angle


def test_home_pose_is_reached_and_far_from_the_axis_angle_wrap():
    sim = ArmSim(image_size=0)
    p, r = sim.tcp_pose(sim.home_q)
    np.testing.assert_allclose(p, HOME_TCP_POSITION, atol=1e-5)
    np.testing.assert_allclose(r, HOME_TCP_ROTATION, atol=1e-5)
    assert np.linalg.norm(matrix_to_axis_angle(r)) < 0.75 * np.pi


def _scene() -> Scene:
    return Scene((0.45, -0.18), 0.2, (0.45, 0.18), "red", "green", obstacle=False)


def test_wrench_is_zero_at_rest_and_equals_a_push_on_the_hand():
    sim = ArmSim(image_size=0)
    sim.reset(_scene())
    for _ in range(100):
        sim.step(HOME_TCP_POSITION, HOME_TCP_ROTATION, -1.0)
    np.testing.assert_allclose(sim.external_wrench(), 0.0, atol=0.05)
    push = np.array([2.0, -3.0, 4.0])
    hand = sim.model.body("hand").id
    sim.data.xfrc_applied[hand, :3] = push
    for _ in range(200):
        sim.step(HOME_TCP_POSITION, HOME_TCP_ROTATION, -1.0)
    wrench = sim.external_wrench()
    np.testing.assert_allclose(wrench[:3], push, atol=0.1)
    # applied at the hand's centre of mass: the torque about the sensor is arm x force
    arm = sim.data.xipos[hand] - sim.data.site_xpos[sim.model.site("ft").id]
    np.testing.assert_allclose(wrench[3:], np.cross(arm, push), atol=0.01)
