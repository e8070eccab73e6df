# Franka + Robotiq pick-and-place recordings (LeRobot v2.1) -> the policy's vectors.
#
# State (14): the upstream LIBERO layout first (eef position 3, axis-angle 3, gripper 2),
# then a wrench channel for force feedback. The recordings have no force-torque column, so
# the wrench is zero-filled and reported in PolicyDataset.missing_channels.
# eef_rotation in these recordings is an Euler triple whose roll sits at +-pi (it wraps
# within an episode); the axis-angle comes from the (w, x, y, z) quaternion instead.
# Gripper: the first two Robotiq joint positions (both open at 0, closing towards 0.79).
#
# Action (7): delta eef position 3 and delta rotation 3, q99-normalised from
# meta/stats.json; gripper close command raw (-1 open, +1 close), as upstream.
name: neurovla_sim_pick_place
camera: video.ego_view
match:
  robot_type: franka_robotiq
  features: [state.eef_quaternion, action.delta_eef_rotation]
state:
  - {name: eef_position, column: state.eef_position, size: 3}
  - {name: eef_axis_angle, column: state.eef_quaternion, size: 3,
     transform: quat_wxyz_to_axis_angle}
  - {name: gripper, column: state.gripper_width, indices: [0, 1], size: 2}
  - {name: wrench, column: state.wrench, size: 6, required: false}
action:
  - {name: delta_eef_position, column: action.delta_eef_position, size: 3, normalize: q99}
  - {name: delta_eef_rotation, column: action.delta_eef_rotation, size: 3, normalize: q99}
  - {name: gripper, column: action.gripper_close, size: 1}
