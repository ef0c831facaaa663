# Identification run (issue 21, docs/identification.md): the arm holds three poses at
# elbow angles 0.6, 1.4 and 2.2 rad, its motor references excited by odd multisines
# (axis 1 and axis 2 on interleaved lines, 1-150 Hz), the position loop closed, no
# process force. 27 s of simulated time: per pose a 1 s move, a fade-in period, six
# analysed periods of 1 s, a fade-out period. Torque peaks at 0.6 / 0.3 N m (amplifier
# limit 1.1 N m), joint deflection at 1.2e-3 / 1.7e-3 rad (the paper's cut: ~1.4e-3 rad).
# Loaded after robot.yaml for every node; `flexjoint identify BAG --out FILE` reads it.
/**:
  ros__parameters:
    scenario:
      name: identification
      duration_s: 0.0                 # 0: every pose (excitation.* below)
    excitation:
      enabled: true
      pose_q1_rad: [0.0, 0.3, -0.3]
      pose_q2_rad: [0.6, 1.4, 2.2]
      move_s: 1.0
      period_s: 1.0
      periods: 6
      band_hz: [1.0, 150.0]
      lines_per_axis: 24
      amplitude_rad: [1.0e-4, 1.5e-4]
      corner_hz: 20.0
/**/process_force:
  ros__parameters:
    process_model: none
