"""The scripted expert: a pick-and-place without an obstacle ends with the cube on the pad;
the withdrawal reflex starts past the contact threshold, by known answers."""

from __future__ import annotations

import numpy as np
import pytest

from neurovla_host.expert import ExpertParams, ScriptedExpert, obs_time
from neurovla_host.robot_sim import HOME_TCP_POSITION, HOME_TCP_ROTATION, ArmSim, Observation, Scene


def _scene() -> Scene:
    return Scene((0.45, -0.18), 0.2, (0.45, 0.18), "red", "green", obstacle=False)


def test_expert_places_the_cube_without_an_obstacle():
    sim = ArmSim(image_size=0)
    scene = _scene()
    sim.reset(scene)
    obs = sim.observe()
    expert = ScriptedExpert(scene, obs.eef_position, obs.eef_rotation)
    for _ in range(3000):
        obs = sim.observe()
        position, rotation, grip = expert.act(obs)
        if expert.done:
            break
        sim.step(position, rotation, grip)
    assert expert.done and not expert.events
    cube = sim.cube_position()
    assert np.hypot(*(cube[:2] - scene.pad_xy)) < 0.02 and cube[2] < 0.025


def _observe(position, force) -> Observation:
    """A measurement with only the TCP position and the wrist force that the reflex reads."""
    return Observation(np.zeros(7), np.zeros(7), np.array(position, dtype=np.float64),
                       HOME_TCP_ROTATION.copy(), np.zeros(2), np.zeros(2),
                       np.concatenate([np.asarray(force, dtype=np.float64), np.zeros(3)]),
                       False)


@pytest.mark.parametrize("push", [3.9, 4.5])
def test_a_wrench_off_its_baseline_by_more_than_the_threshold_starts_a_withdrawal(push):
    expert = ScriptedExpert(_scene(), HOME_TCP_POSITION, HOME_TCP_ROTATION)
    weight = [0.0, 0.0, -1.0]  # a steady reading is the baseline, whatever its value
    for _ in range(5):
        expert.act(_observe(expert.position, weight))
    assert expert.phase == "approach" and not expert.events
    measured = expert.position + np.array([0.01, 0.0, 0.0])
    position, _, _ = expert.act(_observe(measured, [0.0, -push, -1.0]))
    if push < ExpertParams().contact_force:
        assert expert.phase == "approach" and not expert.events
        return
    normal = np.array([0.0, -1.0, 0.0])
    # the commanded pose jumps back to the measured one, 1 mm out along the contact normal
    np.testing.assert_allclose(position, measured + normal * 0.001, atol=1e-15)
    assert expert.phase == "withdraw"
    assert expert.events == [{"time": obs_time(5 * expert.dt), "phase": "approach",
                              "normal": normal.tolist()}]
    p = ExpertParams()
    steps = 0
    while expert.phase == "withdraw":
        before = expert.position.copy()
        expert.act(_observe(measured, [0.0, -push, -1.0]))
        np.testing.assert_allclose(expert.position - before, normal * p.withdraw_speed
                                   * expert.dt, atol=1e-15)
        steps += 1
    assert round(p.withdraw_time / expert.dt) <= steps <= round(p.withdraw_time / expert.dt) + 1
    assert expert.phase == "climb"
