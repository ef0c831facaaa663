# Parameters every node shares: Table 1 of the paper (with the two corrections of
# docs/paper_corrections.md), joint names and the control period. Loaded before
# each node's own file; a later file (e.g. observer.yaml) may override a value.
/**:
  ros__parameters:
    joint_names: [joint1, joint2]
    control_period_s: 1.0e-4          # the plant owns it; others refuse other stamps
    robot:
      link_lengths_m: [0.40, 0.25]
      link_masses_kg: [12.70, 4.35]
      spindle_mass_kg: 1.34
      gear_ratios: [157.0, 80.0]
      joint_stiffness_nm_per_rad: [3.67e+4, 8.90e+3]
      com_distances_m: [0.153, 0.084]
      torque_constants_nm_per_v: [0.1099, 0.1099]   # K_e2: Table 1 prints K_2 (8.90e+3)
      motor_inertias_kg_m2: [1.50e-4, 1.018e-4]     # J_m2: fitted to K_i2, K_p2 (eq. 37)
      motor_friction_nms_per_rad: [7.18e-5, 2.58e-5]
      joint_friction_nms_per_rad: [10.0, 10.0]
