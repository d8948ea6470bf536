# The Franka Panda (7 joints, example-robot-data's panda.urdf, fingers locked) regulating its full pose (6-D task:
# position [m] and the rotation vector to the goal orientation [rad]) at 1 kHz. Redundant (n = 7 > m = 6): the
# null-space term damps the self-motion and holds the elbow near its start (null_space_damping, _stiffness).
# Start: a ready pose away from singularities (smallest singular value of the 6 x 7 Jacobian 0.21). Goal: 10 cm away
# (5.77 cm on each axis) and 30 deg away (about the tool's (1, 1, 0) axis). Disturbance: the paper's
# pulse scaled to 2 N m on every joint (the wrist drives give 12 N m).
# Checked: ppc-check --params config/panda_pose_1khz.yaml --delay 1 (feasible); ppc-simulate --delay 1 (held 10 s).
#   ros2 run ppc_sim_pkg sim_node --ros-args --params-file config/panda_pose_1khz.yaml
#   ros2 run ppc_controller_pkg controller_node --ros-args --params-file config/panda_pose_1khz.yaml
ppc_sim:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/panda_description/urdf/panda.urdf   # the controller's: one model for both nodes
    joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]   # the fingers locked
    rate_hz: 1000.0
    mode: realtime
    integrator: rk4
    integrator_step: 0.001
    initial_joint_positions: [0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785]   # [rad]
    disturbance: scaled
    disturbance_scale: 2.0
    command_timeout: 0.05
    # This set exceeds the arm's URDF velocity limits at the start (ppc-simulate --delay 1, peaks: panda_joint4
    # 3.03 rad/s against 2.175 (139 %), joint5 5.09 and joint6 6.90 against 2.61 (195 %, 265 %); over from t = 0.006 s):
    # a real robot would stop itself (on_limit: reflex); the sim only reports it here, so the
    # run goes on and shows the funnel. ppc-check and ppc-analyze name the excess.
    on_limit: report
ppc_controller:
  ros__parameters:
    robot_description_file: package://example-robot-data/robots/panda_description/urdf/panda.urdf
    base_frame: panda_link0
    ee_frame: panda_hand_tcp
    joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    task_space: pose
    # T2 with beta > 0 keeps integrating at rho_inf (T1's k(t) -> 0 leaves the gravity residue to the transformed
    # term, at 0.9 rho_inf); M = 1: a symmetric funnel, since gravity pulls some components across zero at the start.
    transformation: T2
    M: 1.0
    beta: 1.0
    #    x       y       z       rx    ry    rz
    Kp: [3000.0, 3000.0, 3000.0, 60.0, 60.0, 60.0]     # [N/m], [N m/rad]
    Kv: [150.0, 150.0, 150.0, 3.0, 3.0, 3.0]           # [N s/m], [N m s/rad]
    KI: [3000.0, 3000.0, 3000.0, 60.0, 60.0, 60.0]     # [N/(m s)], [N m/(rad s)]
    k_eps: 0.002
    rho_0_per_axis: [0.1, 0.1, 0.1, 0.6, 0.6, 0.6]      # [m], [rad]
    rho_inf_per_axis: [0.005, 0.005, 0.005, 0.02, 0.02, 0.02]
    l: 2.0
    null_space_damping: 20.0      # [1/s]
    null_space_stiffness: 100.0   # [1/s^2], critically damped with 20 1/s
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
ppc_scenario:
  ros__parameters:
    goal_position: [0.491368, 0.057735, 0.381144]                          # [m] in panda_link0
    goal_orientation: [-0.965925807, -0.000192298, -0.182976264, 0.183049133]  # (x, y, z, w)
    duration: 10.0
