# The paper's milling pass (Table 2): a 520 mm tool line at 0.06 m/s along +y,
# cutting a 460 mm aluminium edge 5 mm wide (about 500 mm from first to last
# contact). Loaded after robot.yaml for every node.
/**:
  ros__parameters:
    scenario:
      name: paper_milling
      duration_s: 0.0                 # 0: the whole path (dwell, ramps, cruise)
    path:
      line_origin_m: [0.45, -0.26]    # start of the tool line, base_link
      line_direction: [0.0, 1.0]      # feed along +y (Table 2: forward speed y-dot)
      length_m: 0.52
      speed_m_s: 0.06
      ramp_s: 0.25                    # quintic speed ramps
      dwell_s: 0.05
      elbow: 1                        # q2 > 0
    workpiece:
      line_origin_m: [0.45, -0.26]
      line_direction: [0.0, 1.0]
      stock_start_m: 0.03             # first corner at y = -0.23 m
      stock_end_m: 0.49               # last corner at y = +0.23 m
      edge_offset_m: 0.005            # R - a_e: cut width a_e = 5 mm
      stock_depth_m: 0.05
      material_side: right            # +x of a +y feed
    milling:
      tool_radius_m: 0.010
      depth_of_cut_m: 0.002
      specific_cutting_force_n_per_m2: 1.9e+9
      radial_force_ratio: 0.3         # K_r: Tlusty & MacNeil (1975), the paper's ref. [18]
      spindle_speed_rpm: 18000.0
      teeth: 4
      spindle_direction: ccw          # with the stock on the right: up milling
/**/process_force:
  ros__parameters:
    process_model: milling            # milling | none | fsw (config/scenario_fsw.yaml)
# the visualizer draws the stock (milling) or the two sheets (fsw): the same process
/**/visualizer:
  ros__parameters:
    process_model: milling
