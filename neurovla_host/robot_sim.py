"""A 7-DoF arm in MuJoCo with a wrist force/torque sensor, and the scenes it works in.

The model (:data:`MJCF`) is the project's own: a table, a 7-joint arm of alternating yaw and
pitch joints (shoulder at 0.3 m, 0.35 m upper arm and forearm) whose bodies carry gravity
compensation, joint position servos, a parallel two-finger gripper behind a 6-axis
force/torque sensor, a 4 cm cube, a target pad, an optional obstacle and a fixed camera.
:func:`sample_scene` draws an episode's layout (:class:`Scene`).

Control runs in three layers, as on a real cell:

* the **expert** (:class:`~neurovla_host.expert.ScriptedExpert`, its own module) commands
  the tool centre point (TCP) pose: each control step it moves the commanded pose by a
  bounded increment (that increment is the recorded 7-d delta end-effector action) and sets
  the gripper command;
* the **inverse kinematics** (:meth:`ArmSim.solve_ik`) turns the commanded pose into joint
  targets by damped least squares, with a null-space pull towards the home posture;
* the joint **servos** track those targets in the physics at 1 kHz.

Frames. Positions are in the base (world) frame, metres. The TCP frame has its x axis along
the approach direction (pointing down at home), so the home orientation is a 90 degree
rotation and the axis-angle state stays far from its wrap at pi. The wrench is the
external wrench on the hand (what the environment and a held object apply to it), in the
base frame, torque about the sensor point: the sensor's reading minus the static weight of
the hand below it, as a force/torque driver's tool compensation does.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from spinal_hw.errors import SimulatorError

from .rotations import matrix_to_axis_angle, matrix_to_quat_wxyz, quat_wxyz_about_z

__all__ = [
    "CONTROL_HZ",
    "MJCF",
    "PHYSICS_HZ",
    "ArmSim",
    "Observation",
    "Scene",
    "sample_scene",
]

PHYSICS_HZ = 1000
CONTROL_HZ = 200
SUBSTEPS = PHYSICS_HZ // CONTROL_HZ
ARM_JOINTS = tuple(f"j{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_l", "finger_r")
FINGER_OPEN = 0.04
CUBE_HALF = 0.02
TABLE_Z = 0.0

#: Named colours for the cube and the pad (the instruction names them).
COLOURS = {
    "red": (0.85, 0.15, 0.12, 1.0),
    "green": (0.15, 0.7, 0.2, 1.0),
    "blue": (0.15, 0.3, 0.85, 1.0),
    "yellow": (0.9, 0.8, 0.1, 1.0),
    "purple": (0.55, 0.2, 0.7, 1.0),
}

MJCF = """
<mujoco model="spinal_arm7">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="256" offheight="256"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5"/>
  </visual>
  <default>
    <joint damping="3" armature="0.1"/>
    <position kp="900" kv="45"/>
    <default class="link">
      <geom type="capsule" size="0.04" rgba="0.82 0.82 0.86 1" contype="1" conaffinity="0"/>
    </default>
    <default class="finger">
      <geom type="box" size="0.012 0.006 0.035" friction="1.5 0.02 0.002" condim="4"
            rgba="0.2 0.2 0.22 1" contype="1" conaffinity="0" mass="0.03"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.58 0.52 0.45"
             rgb2="0.5 0.45 0.4" width="64" height="64"/>
    <material name="table" texture="grid" texrepeat="6 6"/>
  </asset>
  <worldbody>
    <light pos="0.4 -0.4 1.6" dir="-0.1 0.3 -1" diffuse="0.6 0.6 0.6"/>
    <geom name="table" type="plane" size="1.2 1.2 0.05" material="table"/>
    <camera name="front" pos="1.15 0 1.05" xyaxes="0 1 0 -0.745 0 0.667" fovy="55"/>
    <body name="base">
      <geom type="cylinder" size="0.07 0.05" pos="0 0 0.05" rgba="0.3 0.3 0.35 1"
            contype="0" conaffinity="0"/>
      <body name="link1" pos="0 0 0.1" gravcomp="1">
        <joint name="j1" axis="0 0 1" range="-2.9 2.9"/>
        <geom class="link" fromto="0 0 0 0 0 0.2" contype="0"/>
        <body name="link2" pos="0 0 0.2" gravcomp="1">
          <joint name="j2" axis="0 1 0" range="-1.8 1.8"/>
          <geom class="link" fromto="0 0 0 0 0 0.175" size="0.038"/>
          <body name="link3" pos="0 0 0.175" gravcomp="1">
            <joint name="j3" axis="0 0 1" range="-2.9 2.9"/>
            <geom class="link" fromto="0 0 0 0 0 0.175" size="0.036"/>
            <body name="link4" pos="0 0 0.175" gravcomp="1">
              <joint name="j4" axis="0 1 0" range="-2.9 2.9"/>
              <geom class="link" fromto="0 0 0 0 0 0.175" size="0.034"/>
              <body name="link5" pos="0 0 0.175" gravcomp="1">
                <joint name="j5" axis="0 0 1" range="-2.9 2.9"/>
                <geom class="link" fromto="0 0 0 0 0 0.175" size="0.032"/>
                <body name="link6" pos="0 0 0.175" gravcomp="1">
                  <joint name="j6" axis="0 1 0" range="-2.9 2.9"/>
                  <geom class="link" fromto="0 0 0 0 0 0.07" size="0.03"/>
                  <body name="link7" pos="0 0 0.07" gravcomp="1">
                    <joint name="j7" axis="0 0 1" range="-2.9 2.9"/>
                    <geom class="link" type="cylinder" size="0.032 0.015" pos="0 0 0.015"
                          rgba="0.35 0.35 0.4 1"/>
                    <body name="hand" pos="0 0 0.03">
                      <site name="ft" size="0.008" rgba="1 0.5 0 1"/>
                      <geom name="palm" type="box" size="0.025 0.055 0.015" pos="0 0 0.015"
                            rgba="0.25 0.25 0.3 1" contype="1" conaffinity="0" mass="0.25"/>
                      <site name="tcp" pos="0 0 0.085" xyaxes="0 0 1 0 1 0" size="0.004"
                            rgba="0 1 0 0"/>
                      <body name="finger_l" pos="0 0 0.03">
                        <joint name="finger_l" type="slide" axis="0 1 0" range="0 0.04"
                               damping="8" armature="0.01"/>
                        <geom name="finger_l" class="finger" pos="0 0.006 0.035"/>
                      </body>
                      <body name="finger_r" pos="0 0 0.03">
                        <joint name="finger_r" type="slide" axis="0 -1 0" range="0 0.04"
                               damping="8" armature="0.01"/>
                        <geom name="finger_r" class="finger" pos="0 -0.006 0.035"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="cube" pos="0.45 -0.18 0.02">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="0.02 0.02 0.02" mass="0.05" condim="4"
            friction="1.5 0.02 0.002" rgba="0.85 0.15 0.12 1"/>
    </body>
    <body name="pad" pos="0.45 0.18 0.0005">
      <geom name="pad" type="box" size="0.045 0.045 0.0005" contype="0" conaffinity="0"
            rgba="0.15 0.7 0.2 1"/>
    </body>
    <body name="obstacle" pos="3 3 0.1">
      <geom name="obstacle" type="box" size="0.025 0.09 0.1" rgba="0.45 0.3 0.2 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="j1" joint="j1"/>
    <position name="j2" joint="j2"/>
    <position name="j3" joint="j3"/>
    <position name="j4" joint="j4"/>
    <position name="j5" joint="j5" kp="500" kv="25"/>
    <position name="j6" joint="j6" kp="500" kv="25"/>
    <position name="j7" joint="j7" kp="300" kv="15"/>
    <position name="finger_l" joint="finger_l" kp="300" kv="10" ctrlrange="0 0.04"
              forcerange="-12 12"/>
    <position name="finger_r" joint="finger_r" kp="300" kv="10" ctrlrange="0 0.04"
              forcerange="-12 12"/>
  </actuator>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>
"""


#: TCP orientation at home: approach axis (TCP x) down, fingers closing along world x, so
#: that a carry along y meets an obstacle across the fingers' slide axes (a stiff path to
#: the wrist sensor) rather than along them.
HOME_TCP_ROTATION = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
HOME_TCP_POSITION = np.array([0.32, 0.0, 0.36])


# ----------------------------------------------------------------------------------------
# scene


@dataclass(frozen=True)
class Scene:
    """The randomised layout of one episode.

    Attributes
    ----------
    cube_xy : tuple of float
        Cube centre on the table, metres.
    cube_yaw : float
        Cube rotation about the vertical, radians (the expert aligns the gripper to it).
    pad_xy : tuple of float
        Target pad centre.
    cube_colour, pad_colour : str
        Keys of :data:`COLOURS`; the instruction names them.
    obstacle : bool
        Whether a block stands in the carrying path (the expert does not know of it).
    obstacle_xy : tuple of float
        Its centre (ignored without ``obstacle``).
    obstacle_height : float
        Its height, metres: above the carrying height, below the climb height.
    """

    cube_xy: tuple[float, float]
    cube_yaw: float
    pad_xy: tuple[float, float]
    cube_colour: str
    pad_colour: str
    obstacle: bool
    obstacle_xy: tuple[float, float] = (3.0, 3.0)
    obstacle_height: float = 0.2

    @property
    def instruction(self) -> str:
        return f"Put the {self.cube_colour} cube on the {self.pad_colour} pad."


def sample_scene(rng: np.random.Generator, obstacle: bool) -> Scene:
    """Draw a :class:`Scene` from ``rng`` (the same draws whether or not ``obstacle``)."""
    cube_xy = (float(rng.uniform(0.38, 0.52)), float(rng.uniform(-0.24, -0.12)))
    cube_yaw = float(rng.uniform(-0.5, 0.5))
    pad_xy = (float(rng.uniform(0.38, 0.52)), float(rng.uniform(0.12, 0.24)))
    names = sorted(COLOURS)
    i, j = rng.choice(len(names), size=2, replace=False)
    along = float(rng.uniform(0.4, 0.6))
    height = float(rng.uniform(0.19, 0.23))
    ox = cube_xy[0] + along * (pad_xy[0] - cube_xy[0])
    oy = cube_xy[1] + along * (pad_xy[1] - cube_xy[1])
    return Scene(cube_xy, cube_yaw, pad_xy, names[int(i)], names[int(j)], obstacle,
                 (ox, oy) if obstacle else (3.0, 3.0), height)


# ----------------------------------------------------------------------------------------
# simulation


@dataclass
class Observation:
    """What the robot measures at one control step (all float64 arrays)."""

    joints: np.ndarray
    joints_velocity: np.ndarray
    eef_position: np.ndarray
    eef_rotation: np.ndarray
    gripper: np.ndarray
    gripper_velocity: np.ndarray
    wrench: np.ndarray
    obstacle_contact: bool

    @property
    def eef_quaternion(self) -> np.ndarray:
        return matrix_to_quat_wxyz(self.eef_rotation)


def _import_mujoco():
    # The recorder renders offscreen on the CPU; an explicit MUJOCO_GL (egl, glfw) wins.
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    # Mesa's llvmpipe rasterises on one thread per core by default; the same seed gave
    # different pixels in long test runs, so the renderer runs on the calling thread (the
    # camera images are 96 x 96: nothing to gain from threads). An explicit setting wins.
    os.environ.setdefault("LP_NUM_THREADS", "0")
    try:
        import mujoco
    except ImportError as err:
        raise SimulatorError(f"the recorder needs the 'mujoco' package ({err}); run make "
                             f"setup") from None
    except RuntimeError as err:
        # mujoco picks its GL backend at import and refuses an unknown MUJOCO_GL there
        raise SimulatorError(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: "
                             f"{' '.join(str(err).split())}") from None
    return mujoco


class ArmSim:
    """The MuJoCo model of :data:`MJCF` with its servos, IK and camera.

    Parameters
    ----------
    image_size : int
        Side of the square camera image, pixels (0: no renderer).
    """

    def __init__(self, image_size: int = 96):
        mj = self._mj = _import_mujoco()
        self.model = mj.MjModel.from_xml_string(MJCF)
        self.data = mj.MjData(self.model)
        self._kin = mj.MjData(self.model)
        m = self.model
        self._arm_q = np.array([m.jnt_qposadr[m.joint(n).id] for n in ARM_JOINTS])
        self._arm_v = np.array([m.jnt_dofadr[m.joint(n).id] for n in ARM_JOINTS])
        self._fing_q = np.array([m.jnt_qposadr[m.joint(n).id] for n in FINGER_JOINTS])
        self._fing_v = np.array([m.jnt_dofadr[m.joint(n).id] for n in FINGER_JOINTS])
        self._range = m.jnt_range[[m.joint(n).id for n in ARM_JOINTS]].copy()
        self._tcp = m.site("tcp").id
        self._ft = m.site("ft").id
        self._hand = m.body("hand").id
        self._cube_q = m.jnt_qposadr[m.joint("cube").id]
        self._obstacle_geom = m.geom("obstacle").id
        self._obstacle_body = m.body("obstacle").id
        self._robot_geoms = np.array([g for g in range(m.ngeom)
                                      if m.geom_bodyid[g] not in (0, m.body("cube").id,
                                                                  self._obstacle_body)])
        self._cube_geom = m.geom("cube").id
        adr = m.sensor_adr
        self._force_adr = int(adr[m.sensor("ft_force").id])
        self._torque_adr = int(adr[m.sensor("ft_torque").id])
        self._hand_mass = float(m.body_subtreemass[self._hand])
        self._jac_p = np.zeros((3, m.nv))
        self._jac_r = np.zeros((3, m.nv))
        self.home_q = np.array([0.0, 0.45, 0.0, 1.75, 0.0, 0.94, 0.0])
        self.image_size = int(image_size)
        self._renderer = None
        if self.image_size:
            try:
                self._renderer = mj.Renderer(m, self.image_size, self.image_size)
            except Exception as err:  # any GL failure means one thing to the user
                raise SimulatorError(
                    f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')}"
                    f" ({' '.join(str(err).split())[:120]}); osmesa needs Debian's "
                    f"libosmesa6 (make setup installs it)") from None
        # no null-space pull here: it would bias the home pose towards the initial guess
        self.home_q = self.solve_ik(self.home_q, HOME_TCP_POSITION, HOME_TCP_ROTATION,
                                    iterations=200, null_gain=0.0)
        self.q_cmd = self.home_q.copy()

    def close(self) -> None:
        """Free the renderer's GL context (deterministically, not at interpreter exit)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- kinematics ---------------------------------------------------------------------

    def tcp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position and rotation matrix at arm joint angles ``q`` (forward kinematics)."""
        kin = self._kin
        kin.qpos[self._arm_q] = q
        self._mj.mj_kinematics(self.model, kin)
        return kin.site_xpos[self._tcp].copy(), kin.site_xmat[self._tcp].reshape(3, 3).copy()

    def solve_ik(self, q: np.ndarray, position: np.ndarray, rotation: np.ndarray,
                 iterations: int = 3, damping: float = 0.03, null_gain: float = 0.05
                 ) -> np.ndarray:
        """Joint angles near ``q`` that put the TCP at ``position``/``rotation``.

        Damped least squares on the 6 x 7 site Jacobian; the redundant degree of freedom
        is pulled towards the home posture in the Jacobian's null space, so the elbow does
        not drift over an episode.
        """
        mj, kin = self._mj, self._kin
        q = np.array(q, dtype=np.float64)
        for _ in range(iterations):
            p, r = self.tcp_pose(q)
            mj.mj_comPos(self.model, kin)
            mj.mj_jacSite(self.model, kin, self._jac_p, self._jac_r, self._tcp)
            jac = np.vstack([self._jac_p[:, self._arm_v], self._jac_r[:, self._arm_v]])
            err = np.concatenate([position - p, matrix_to_axis_angle(rotation @ r.T)])
            jjt = jac @ jac.T + damping ** 2 * np.eye(6)
            dq = jac.T @ np.linalg.solve(jjt, err)
            pinv = jac.T @ np.linalg.solve(jjt, np.eye(6))
            dq += (np.eye(7) - pinv @ jac) @ (null_gain * (self.home_q - q))
            q = np.clip(q + dq, self._range[:, 0], self._range[:, 1])
        return q

    # -- episode ------------------------------------------------------------------------

    def reset(self, scene: Scene) -> None:
        """Put the arm at home, open the gripper and lay out ``scene``."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        d.qpos[self._arm_q] = self.home_q
        d.qpos[self._fing_q] = FINGER_OPEN
        c = self._cube_q
        d.qpos[c:c + 3] = (scene.cube_xy[0], scene.cube_xy[1], TABLE_Z + CUBE_HALF)
        d.qpos[c + 3:c + 7] = quat_wxyz_about_z(scene.cube_yaw)
        m.body_pos[m.body("pad").id][:2] = scene.pad_xy
        m.geom_rgba[self._cube_geom] = COLOURS[scene.cube_colour]
        m.geom_rgba[m.geom("pad").id] = COLOURS[scene.pad_colour]
        h = scene.obstacle_height
        m.body_pos[self._obstacle_body] = (scene.obstacle_xy[0], scene.obstacle_xy[1],
                                           TABLE_Z + 0.5 * h)
        m.geom_size[self._obstacle_geom][2] = 0.5 * h
        # the wall stands across the carrying path, so the arm meets it face on
        dx = scene.pad_xy[0] - scene.cube_xy[0]
        dy = scene.pad_xy[1] - scene.cube_xy[1]
        yaw = math.atan2(dy, dx)
        m.body_quat[self._obstacle_body] = quat_wxyz_about_z(yaw)
        self.q_cmd = self.home_q.copy()
        d.ctrl[:7] = self.q_cmd
        d.ctrl[7:9] = FINGER_OPEN
        mj.mj_forward(m, d)

    def step(self, position: np.ndarray, rotation: np.ndarray, gripper_close: float) -> None:
        """Apply one control step: IK to the commanded pose, then the physics substeps."""
        self.q_cmd = self.solve_ik(self.q_cmd, position, rotation)
        self.data.ctrl[:7] = self.q_cmd
        self.data.ctrl[7:9] = 0.0 if gripper_close > 0 else FINGER_OPEN
        for _ in range(SUBSTEPS):
            self._mj.mj_step(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def cube_position(self) -> np.ndarray:
        return self.data.qpos[self._cube_q:self._cube_q + 3].copy()

    def external_wrench(self) -> np.ndarray:
        """The external wrench on the hand in the base frame (module docstring), ``[6]``."""
        d = self.data
        rot = d.site_xmat[self._ft].reshape(3, 3)
        # MuJoCo's force/torque sensors give the wrench the wrist exerts on the hand (at
        # rest: its weight, upwards). The hand's balance, accelerations neglected as a
        # tool compensation does: wrist + weight + external = 0.
        f_wrist = rot @ d.sensordata[self._force_adr:self._force_adr + 3]
        t_wrist = rot @ d.sensordata[self._torque_adr:self._torque_adr + 3]
        weight = self._hand_mass * self.model.opt.gravity
        arm = d.subtree_com[self._hand] - d.site_xpos[self._ft]
        return np.concatenate([-f_wrist - weight, -t_wrist - np.cross(arm, weight)])

    def obstacle_contact(self) -> bool:
        """Whether the obstacle touches the robot or the cube now (ground truth)."""
        d = self.data
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            if self._obstacle_geom in (g1, g2):
                return True
        return False

    def observe(self) -> Observation:
        d = self.data
        return Observation(
            joints=d.qpos[self._arm_q].copy(), joints_velocity=d.qvel[self._arm_v].copy(),
            eef_position=d.site_xpos[self._tcp].copy(),
            eef_rotation=d.site_xmat[self._tcp].reshape(3, 3).copy(),
            gripper=d.qpos[self._fing_q].copy(), gripper_velocity=d.qvel[self._fing_v].copy(),
            wrench=self.external_wrench(), obstacle_contact=self.obstacle_contact())

    def render(self) -> np.ndarray:
        """The front camera's image ``[H, W, 3]`` uint8 RGB."""
        if self._renderer is None:
            raise SimulatorError("ArmSim was built with image_size 0: no renderer")
        self._renderer.update_scene(self.data, "front")
        return self._renderer.render().copy()
