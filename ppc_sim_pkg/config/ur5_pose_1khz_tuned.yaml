# Tuned by ppc-tune from config/ur5_pose_1khz.yaml on 2026-12-24 08:13 UTC, for 1000 Hz and commands up to 2 period(s) late:
#   ppc-tune --params config/ur5_pose_1khz.yaml --delay 2 --out ppc_sim_pkg/config/ur5_pose_1khz_tuned.yaml --trials 48 --seed 0 --range Kp=30:6000 --range Kv=5:300 --range KI=30:6000 --range k_eps=0.0002:0.02 --range rho_0=0.1:0.25 --range l=0.5:4
# Search: Optuna 5.0.0 TPE (constrained, multivariate), seed 0, 48 trials in batches of 4 (3 feasible), 72 s on 2 worker(s); selected trial 39.
#   ranges (first component; the others keep the input's ratios; log scale): Kp 30..6000, Kv 5..300, KI 30..6000, k_eps 0.0002..0.02, beta 0.1..10, rho_inf 0.00125..0.02, l 0.5..4, rho_0 0.1..0.25
#   objective: settling time + 1 s x log10(final |e| / tolerance) at the worst delay; tolerance 0.01, 0.01, 0.01, 0.04, 0.04, 0.04
#   constraints at delays 0, 1, 2: the linearised verdict feasible, the funnel held in the simulated scenario (disturbance included), effort and velocity within the URDF's limits, torque rate <= 1000 N m/s from zero (default for a robot with drives: libfranka's)
#   changed from the input: Kp 3000 -> 31.16, Kv 150 -> 156.5, KI 3000 -> 3931, k_eps 0.002 -> 0.004503, beta 1 -> 2.791, rho_inf 0.005 -> 0.01124, l 2 -> 0.7048, rho_0 0.1 -> 0.2137
# Achieved (ppc-check --params THIS_FILE --delay 2 --settle-tol 0.01: PASS), settled: every |e_i| below 0.01, 0.01, 0.01, 0.04, 0.04, 0.04 for good (the objective's tolerance):
#   delay 0: linearised feasible x37.1; funnel held, smallest margin 70.9% rho (ry); settled 0.604 s; final |e| 5.65e-14 m; peak torque x0.296 effort, rate 914 N m/s (first 914), speed x0.76 limit
#   delay 1: linearised feasible x18.6; funnel held, smallest margin 70.8% rho (ry); settled 0.604 s; final |e| 5.61e-14 m; peak torque x0.297 effort, rate 914 N m/s (first 914), speed x0.768 limit
#   delay 2: linearised feasible x11.9; funnel held, smallest margin 70.8% rho (ry); settled 0.604 s; final |e| 5.58e-14 m; peak torque x0.299 effort, rate 932.7 N m/s (first 914), speed x0.777 limit
# Against the input at the same tolerance (ppc-check --params config/ur5_pose_1khz.yaml --delay 2 --settle-tol 0.01: FAIL (limits)), worst delay: settled 1.040 s -> 0.604 s, the tuned set settles faster than the input, by 0.436 s; final |e| 5.74e-05 m -> 5.65e-14 m; objective J -1.201 s -> -10.16 s.
# One file configures both nodes; give the same file to both (--params-file).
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
    beta: 2.791
    #    x       y       z       rx    ry    rz
    Kp: [31.16, 31.16, 31.16, 2.077, 2.077, 2.077]     # [N/m], [N m/rad]; the wrist needs more than the Panda's
    Kv: [156.5, 156.5, 156.5, 6.26, 6.26, 6.26]        # [N s/m], [N m s/rad]
    KI: [3931.0, 3931.0, 3931.0, 262.1, 262.1, 262.1]  # [N/(m s)], [N m/(rad s)]
    k_eps: 0.004503
    rho_0_per_axis: [0.2137, 0.2137, 0.2137, 1.282, 1.282, 1.282] # [m], [rad]
    rho_inf_per_axis: [0.01124, 0.01124, 0.01124, 0.04496, 0.04496, 0.04496]
    l: 0.7048
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
ppc_scenario:
  ros__parameters:
    goal_position: [0.667608, 0.166885, 0.192416]                          # [m] in world
    goal_orientation: [0.683115701, -0.683012172, 0.258548328, 0.000273205]  # (x, y, z, w)
    duration: 10.0
