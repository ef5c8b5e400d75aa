# UR3e: Universal Robots' nominal DH table and data-sheet figures (see README.md in this folder).
name: ur3e
label: UR3e
maker: Universal Robots
controller: urscript
urdf: ur3e.urdf
source: >-
  DH: Universal Robots, "DH parameters for calculations of kinematics and dynamics" (the controller's
  default calibration; Universal_Robots_ROS2_Description config/ur3e/default_kinematics.yaml).
  Limits, speeds, torques: Universal_Robots_ROS2_Description config/ur3e/joint_limits.yaml (the
  UR3e user manual's technical specifications). Reach and payload: the UR3e data sheet.
kinematics:
  type: ur_dh           # standard DH with alpha = (pi/2, 0, 0, pi/2, -pi/2, 0)
  d: [0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921]
  a: [0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0]
joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
lower_deg: [-360.0, -360.0, -180.0, -360.0, -360.0, -360.0]
upper_deg: [360.0, 360.0, 180.0, 360.0, 360.0, 360.0]
speed_deg_s: [180.0, 180.0, 180.0, 360.0, 360.0, 360.0]
# UR publishes no joint acceleration limits; MoveIt's UR configurations plan with 5 rad/s^2.
accel_rad_s2: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0]
# Upper arm straight up, forearm raised 45 deg, flange pointing down: far from singularities. Not the family's
# forearm-horizontal home: there the UR3e's flange is 0.30 m above its base plate and the N35, 0.34 m off the
# flange, would be 47 mm into the table (tests/test_arm_home.py); raised, the housing clears it by 0.1 m.
home_deg: [0.0, -90.0, 45.0, -45.0, -90.0, 0.0]
reach_m: 0.5
payload_kg: 3.0
links: {base: base_link, flange: tool0, wrist: wrist_3_link}
# The generated URDF's primitives (python -m vpdrake.robot.make_urdf --robot ur3e).
geometry:
  masses_kg: [2.0, 1.98, 3.4445, 1.437, 0.871, 0.805, 0.261]
  effort_nm: [54.0, 54.0, 28.0, 9.0, 9.0, 9.0]
  shoulder_offset_m: 0.12
  forearm_offset_m: 0.027
  base_top_m: 0.06
  radii_m: {base_flange: 0.064, big: 0.045, elbow: 0.045, upper_tube: 0.038, forearm_cap: 0.038, forearm_tube: 0.032, wrist: 0.032, tool_flange: 0.0315}
