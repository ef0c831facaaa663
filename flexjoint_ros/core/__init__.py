"""
Numerical core of flexjoint_ros: plain numpy/math, no ROS import.

Notation (used in every module of this package)
-----------------------------------------------
q, qd        link-side joint positions (rad) and velocities (rad/s), shape (2,)
q_m, qd_m    motor-side positions and velocities after the gear, q_m = theta / N
             (link units on both sides of the gear, rad and rad/s)
theta        rotor angle (rad), theta = N q_m
gamma_m      motor torque at the rotor, N m (the paper's Gamma_m)
u            motor torque reflected to the link side, u = N gamma_m (N m)
force        process force F of eq. 2, the force the robot applies on the
             workpiece, in base_link axes (N), shape (2,)
Plant state order: (q1, q2, qd1, qd2, q_m1, q_m2, qd_m1, qd_m2).
Times are passed in (``t_s``, ``dt_s``), never read from a clock.
"""
