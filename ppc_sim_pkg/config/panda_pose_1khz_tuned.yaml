# Tuned by ppc-tune from config/panda_pose_1khz.yaml on 2026-12-24 08:15 UTC, for 1000 Hz and commands up to 2 period(s) late:
#   ppc-tune --params config/panda_pose_1khz.yaml --delay 2 --out ppc_sim_pkg/config/panda_pose_1khz_tuned.yaml --trials 96 --seed 0 --range Kp=10:200 --range Kv=50:400 --range KI=300:6000 --range k_eps=0.002:0.05 --range beta=0.5:10 --range rho_inf=0.005:0.03 --range l=0.5:4 --range rho_0=0.1:0.25 --max-settle 1.6
# Search: Optuna 5.0.0 TPE (constrained, multivariate), seed 0, 96 trials in batches of 4 (4 feasible), 116 s on 2 worker(s); selected trial 84.
#   ranges (first component; the others keep the input's ratios; log scale): Kp 10..200, Kv 50..400, KI 300..6000, k_eps 0.002..0.05, beta 0.5..10, rho_inf 0.005..0.03, l 0.5..4, rho_0 0.1..0.25
#   objective: settling time + 1 s x log10(final |e| / tolerance) at the worst delay; tolerance 0.01, 0.01, 0.01, 0.04, 0.04, 0.04
#   constraints at delays 0, 1, 2: the linearised verdict feasible, the funnel held in the simulated scenario (disturbance included), effort and velocity within the URDF's limits, torque rate <= 1000 N m/s from zero (default for a robot with drives: libfranka's), settled within 1.6 s
#   changed from the input: Kp 3000 -> 31.42, Kv 150 -> 103.9, KI 3000 -> 4952, k_eps 0.002 -> 0.01878, beta 1 -> 1.054, rho_inf 0.005 -> 0.02489, l 2 -> 0.5019, rho_0 0.1 -> 0.1349
# Achieved (ppc-check --params THIS_FILE --delay 2 --settle-tol 0.01: PASS), settled: every |e_i| below 0.01, 0.01, 0.01, 0.04, 0.04, 0.04 for good (the objective's tolerance):
#   delay 0: linearised feasible x23.2; funnel held, smallest margin 54.2% rho (rx); settled 1.537 s; final |e| 6.16e-07 m; peak torque x0.362 effort, rate 921.8 N m/s (first 921.8), speed x0.69 limit
#   delay 1: linearised feasible x11.8; funnel held, smallest margin 54.2% rho (rx); settled 1.543 s; final |e| 6.16e-07 m; peak torque x0.367 effort, rate 921.8 N m/s (first 921.8), speed x0.696 limit
#   delay 2: linearised feasible x7.82; funnel held, smallest margin 54.2% rho (rx); settled 1.548 s; final |e| 6.19e-07 m; peak torque x0.372 effort, rate 921.8 N m/s (first 921.8), speed x0.703 limit
# Against the input at the same tolerance (ppc-check --params config/panda_pose_1khz.yaml --delay 2 --settle-tol 0.01: FAIL (limits)), worst delay: settled 1.067 s -> 1.548 s, the tuned set settles SLOWER than the input, by 0.481 s; final |e| 7.1e-05 m -> 6.19e-07 m; objective J -0.8181 s -> -2.452 s.
# One file configures both nodes; give the same file to both (--params-file).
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
    beta: 1.054
    #    x       y       z       rx    ry    rz
    Kp: [31.42, 31.42, 31.42, 0.6284, 0.6284, 0.6284]  # [N/m], [N m/rad]
    Kv: [103.9, 103.9, 103.9, 2.078, 2.078, 2.078]     # [N s/m], [N m s/rad]
    KI: [4952.0, 4952.0, 4952.0, 99.04, 99.04, 99.04]  # [N/(m s)], [N m/(rad s)]
    k_eps: 0.01878
    rho_0_per_axis: [0.1349, 0.1349, 0.1349, 0.8094, 0.8094, 0.8094] # [m], [rad]
    rho_inf_per_axis: [0.02489, 0.02489, 0.02489, 0.09956, 0.09956, 0.09956]
    l: 0.5019
    null_space_damping: 20.0      # [1/s]
    null_space_stiffness: 100.0   # [1/s^2], critically damped with 20 1/s
    torque_limit: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
ppc_scenario:
  ros__parameters:
    goal_position: [0.491368, 0.057735, 0.381144]                          # [m] in panda_link0
    goal_orientation: [-0.965925807, -0.000192298, -0.182976264, 0.183049133]  # (x, y, z, w)
    duration: 10.0
