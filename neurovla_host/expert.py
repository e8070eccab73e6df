"""The scripted pick-and-place expert of the simulated arm (:mod:`neurovla_host.robot_sim`).

:class:`ScriptedExpert` commands the tool centre point (TCP) pose by waypoints: approach
above the cube, descend, grasp, lift, carry to the pad, lower, release and retreat. Each
control step it moves the commanded pose by a bounded increment (speed and acceleration
limits, :class:`ExpertParams`; the increment is the recorded 7-d delta end-effector action)
and sets the gripper command; :class:`~neurovla_host.robot_sim.ArmSim` turns the pose into
joint targets and runs the physics.

The expert withdraws on contact it did not plan for: when the wrist wrench departs from its
recent baseline by more than :attr:`ExpertParams.contact_force` newtons, it pulls the
commanded pose back to the measured one and retreats along the measured force (the contact
normal: the force the obstacle exerts on the hand points away from it), then climbs and
carries on above the obstacle. It reacts on the step after the one whose wrench crossed
the threshold, as a controller reading a sensor would.

Frames and units are the simulator's: base frame, metres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .robot_sim import CONTROL_HZ, CUBE_HALF, TABLE_Z, Observation, Scene
from .rotations import axis_angle_to_matrix, matrix_to_axis_angle, rot_z

__all__ = ["ExpertParams", "ScriptedExpert", "obs_time"]


@dataclass(frozen=True)
class ExpertParams:
    """Limits and thresholds of :class:`ScriptedExpert` (SI units, per second)."""

    speed: float = 0.25
    accel: float = 1.0
    angular_speed: float = 1.0
    hover: float = 0.10
    carry_height: float = 0.15
    climb: float = 0.16
    contact_force: float = 4.0
    baseline_tau: float = 0.05
    withdraw_speed: float = 0.15
    withdraw_time: float = 0.2
    grasp_time: float = 0.35
    release_time: float = 0.25
    settle_tol: float = 0.006


@dataclass
class _Phase:
    name: str
    target: np.ndarray | None = None
    yaw: float | None = None
    grip: float = -1.0
    wait: float = 0.0
    armed: bool = True


@dataclass
class ScriptedExpert:
    """Pick-and-place by waypoints, with a withdrawal reflex on unplanned contact.

    Call :meth:`act` once per control step with the current observation; it returns the
    next commanded TCP pose and gripper command. :attr:`events` logs the reflexes
    (time of detection, contact normal).
    """

    scene: Scene
    start_position: np.ndarray
    start_rotation: np.ndarray
    params: ExpertParams = field(default_factory=ExpertParams)
    dt: float = 1.0 / CONTROL_HZ

    def __post_init__(self):
        p = self.params
        s = self.scene
        cz = TABLE_Z + CUBE_HALF
        cube = np.array([s.cube_xy[0], s.cube_xy[1], cz])
        pad = np.array([s.pad_xy[0], s.pad_xy[1], cz + 0.004])
        # a square cube grasps the same at yaw + k pi/2: take the smallest turn
        yaw = (s.cube_yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4
        up = np.array([0.0, 0.0, 1.0])
        self._plan = [
            _Phase("approach", cube + up * p.hover, yaw),
            _Phase("descend", cube.copy(), yaw, armed=False),
            _Phase("grasp", None, yaw, grip=1.0, wait=p.grasp_time, armed=False),
            _Phase("lift", np.array([cube[0], cube[1], p.carry_height]), yaw, grip=1.0,
                   armed=False),
            _Phase("transport", np.array([pad[0], pad[1], p.carry_height]), 0.0, grip=1.0),
            _Phase("lower", pad.copy(), 0.0, grip=1.0, armed=False),
            _Phase("release", None, 0.0, grip=-1.0, wait=p.release_time, armed=False),
            _Phase("retreat", pad + up * p.hover, 0.0, grip=-1.0, armed=False),
        ]
        self._k = 0
        self._clock = 0.0
        self.position = np.array(self.start_position, dtype=np.float64)
        self.rotation = np.array(self.start_rotation, dtype=np.float64)
        self._base_rotation = self.rotation.copy()
        self._velocity = np.zeros(3)
        self._baseline: np.ndarray | None = None
        self._withdraw_left = 0.0
        self._rearm_at = 0.0
        self._normal = np.zeros(3)
        self._raised = False
        self._time = 0.0
        self.grip = -1.0
        self.events: list[dict] = []
        self.done = False

    @property
    def phase(self) -> str:
        if self._withdraw_left > 0:
            return "withdraw"
        return self._plan[self._k].name if self._k < len(self._plan) else "done"

    def _contact(self, obs: Observation, armed: bool) -> np.ndarray | None:
        f = obs.wrench[:3]
        if self._baseline is None:
            self._baseline = f.copy()
        dev = f - self._baseline
        alpha = self.dt / self.params.baseline_tau
        if armed and self._time >= self._rearm_at and \
                float(np.linalg.norm(dev)) > self.params.contact_force:
            return dev / np.linalg.norm(dev)
        self._baseline = self._baseline + alpha * dev
        return None

    def _move(self, target: np.ndarray, speed: float) -> float:
        """Advance the commanded position towards ``target``; returns the distance left."""
        p = self.params
        delta = target - self.position
        dist = float(np.linalg.norm(delta))
        # speed profile: accelerate at most p.accel, and brake to arrive at rest
        v_now = float(np.linalg.norm(self._velocity))
        v = min(speed, v_now + p.accel * self.dt, math.sqrt(2.0 * p.accel * dist))
        step = min(v * self.dt, dist)
        if dist > 0:
            self.position = self.position + delta / dist * step
            self._velocity = delta / dist * (step / self.dt)
        else:
            self._velocity = np.zeros(3)
        return dist - step

    def _turn(self, yaw: float) -> float:
        target = rot_z(yaw) @ self._base_rotation
        err = matrix_to_axis_angle(target @ self.rotation.T)
        angle = float(np.linalg.norm(err))
        step = min(angle, self.params.angular_speed * self.dt)
        if angle > 0:
            self.rotation = axis_angle_to_matrix(err / angle * step) @ self.rotation
        return angle - step

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, float]:
        """Next commanded TCP position, rotation and gripper command (+1 close, -1 open)."""
        p = self.params
        self._time += self.dt
        phase = self._plan[self._k] if self._k < len(self._plan) else None
        armed = phase is not None and phase.armed and self._withdraw_left <= 0
        normal = self._contact(obs, armed)
        if normal is not None:
            self.events.append({"time": obs_time(self._time - self.dt),
                                "phase": phase.name, "normal": normal.tolist()})
            self._normal = normal
            self._withdraw_left = p.withdraw_time
            # stop pushing at once: the commanded pose jumps back to the measured one
            self.position = obs.eef_position + normal * 0.001
            self._velocity = normal * p.withdraw_speed
            # after the retreat, carry on higher: climb above the obstacle first (once; a
            # second touch while climbing only restarts the climb from where it withdrew)
            if not self._raised:
                self._raised = True
                for later in self._plan[self._k:]:
                    if later.name in ("approach", "transport"):
                        later.target = later.target + np.array([0.0, 0.0, p.climb])
            if phase.name == "climb":
                self._plan.pop(self._k)
            self._plan.insert(self._k, _Phase(
                "climb", self.position + np.array([0.0, 0.0, p.climb]) +
                normal * p.withdraw_speed * p.withdraw_time, phase.yaw, grip=phase.grip))
            self._rearm_at = self._time + p.withdraw_time + 0.15
            self._baseline = None
            return self.position.copy(), self.rotation.copy(), self.grip
        if self._withdraw_left > 0:
            self._withdraw_left -= self.dt
            self.position = self.position + self._normal * p.withdraw_speed * self.dt
            if self._withdraw_left <= 0:
                self._velocity = np.zeros(3)
            return self.position.copy(), self.rotation.copy(), self.grip
        if phase is None:
            self.done = True
            self._velocity = np.zeros(3)
            return self.position.copy(), self.rotation.copy(), self.grip
        self.grip = phase.grip
        left = 0.0
        if phase.target is not None:
            left = self._move(phase.target, p.speed)
        turn = self._turn(phase.yaw) if phase.yaw is not None else 0.0
        if phase.wait > 0:
            self._clock += self.dt
            finished = self._clock >= phase.wait
        else:
            err = float(np.linalg.norm(obs.eef_position - self.position))
            finished = left <= 1e-9 and turn <= 1e-9 and err < p.settle_tol
        if finished:
            self._k += 1
            self._clock = 0.0
        return self.position.copy(), self.rotation.copy(), self.grip


def obs_time(t: float) -> float:
    """Round a control-step time to the microsecond (it is a multiple of the period)."""
    return round(t, 6)
