# The project's own recordings (`spinal-hw record`, spinal_hw/data/sample/): the simulated 7-DoF arm
# with a wrist force/torque sensor (neurovla_host/robot_sim.py) -> the policy's vectors.
#
# State (14): the upstream LIBERO layout (eef position 3, axis-angle 3, gripper 2), then the
# wrench at the wrist (force 3, N; torque 3, N m; base frame, hand weight removed), which
# these recordings do have, so the channel is required.
# The axis-angle comes from the (w, x, y, z) quaternion; the TCP frame is chosen so that the
# home orientation is a 120 degree rotation, away from the axis-angle's wrap at pi.
# Gripper: the two finger positions (0.04 m open each, 0 closed).
#
# Action (7): delta eef position 3 (m per row) and delta rotation 3 (axis-angle rad per row),
# q99-normalised from meta/stats.json; gripper close command raw (-1 open, +1 close).
name: spinal_arm7_pick_place
camera: video.front_view
match:
  robot_type: spinal_arm7
  features: [state.eef_quaternion, state.wrench, action.delta_eef_rotation]
state:
  - {name: eef_position, column: state.eef_position, size: 3}
  - {name: eef_axis_angle, column: state.eef_quaternion, size: 3,
     transform: quat_wxyz_to_axis_angle}
  - {name: gripper, column: state.gripper_width, size: 2}
  - {name: wrench, column: state.wrench, size: 6}
action:
  - {name: delta_eef_position, column: action.delta_eef_position, size: 3, normalize: q99}
  - {name: delta_eef_rotation, column: action.delta_eef_rotation, size: 3, normalize: q99}
  - {name: gripper, column: action.gripper_close, size: 1}
