# The UR5 (6 joints, example-robot-data's ur5_robot.urdf) regulating its full pose (6-D task: position [m] and the
# rotation vector to the goal orientation [rad]) at 1 kHz; n = m = 6, so there is no null space (the null-space gains
# are not used). Start: an elbow-up pose away from singularities (smallest singular value of J 0.23, wrist 2 at
# -90 deg). Goal: 10 cm away (5.77 cm on each axis) and 30 deg away (about the tool's (1, 1, 0) axis). Disturbance:
# the paper's pulse scaled to 2 N m on every joint (the wrist drives give 28 N m).
# Checked: ppc-check --params config/ur5_pose_1khz.yaml --delay 1 (feasible); ppc-simulate --delay 1 (held 10 s).
#   ros2 run ppc_sim_pkg sim_node --ros-args --params-file config/ur5_pose_1khz.yaml
#   ros2 run ppc_controller_pkg controller_node --ros-args --params-file config/ur5_pose_1khz.yaml
ppc_sim:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf   # the controller's: one model for both nodes
    rate_hz: 1000.0
    mode: realtime
    integrator: rk4
    integrator_step: 0.001
    initial_joint_positions: [0.0, -1.2, 1.6, -1.97, -1.5708, 0.0]   # [rad]
    disturbance: scaled
    disturbance_scale: 2.0
    command_timeout: 0.05
    # This set exceeds the arm's URDF velocity limits at the start (ppc-simulate --delay 1: wrist_1_joint
    # crosses its 3.2 rad/s at t = 0.023 s and peaks at 6.78 rad/s, 212 %; wrist_2_joint 5.29 rad/s, 165 %):
    # a real robot would stop itself (on_limit: reflex); the sim only reports it here, so the
    # run goes on and shows the funnel. ppc-check and ppc-analyze name the excess.
    on_limit: report
ppc_controller:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
    base_frame: world
    ee_frame: tool0
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    task_space: pose
    # T2 with beta > 0 keeps integrating at rho_inf (T1's k(t) -> 0 leaves the gravity residue to the transformed
    # term, at 0.9 rho_inf); M = 1: a symmetric funnel, since gravity pulls some components across zero at the start.
    transformation: T2
    M: 1.0
    beta: 1.0
    #    x       y       z       rx    ry    rz
    Kp: [3000.0, 3000.0, 3000.0, 200.0, 200.0, 200.0]  # [N/m], [N m/rad]; the wrist needs more than the Panda's
    Kv: [150.0, 150.0, 150.0, 6.0, 6.0, 6.0]           # [N s/m], [N m s/rad]
    KI: [3000.0, 3000.0, 3000.0, 200.0, 200.0, 200.0]  # [N/(m s)], [N m/(rad s)]
    k_eps: 0.002
    rho_0_per_axis: [0.1, 0.1, 0.1, 0.6, 0.6, 0.6]      # [m], [rad]
    rho_inf_per_axis: [0.005, 0.005, 0.005, 0.02, 0.02, 0.02]
    l: 2.0
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
ppc_scenario:
  ros__parameters:
    goal_position: [0.667608, 0.166885, 0.192416]                          # [m] in world
    goal_orientation: [0.683115701, -0.683012172, 0.258548328, 0.000273205]  # (x, y, z, w)
    duration: 10.0
