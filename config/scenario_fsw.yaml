# Friction stir welding of a 1 mm AA6061 sheet (butt seam, 50 mm) with the Table 1
# robot: a thin-sheet tool (shoulder 6 mm, pin 2 mm x 0.8 mm), 2000 rpm, 8 mm/s
# (480 mm/min), tilt 1 deg. Plunge 1.0 s and dwell 0.5 s inside the path's first
# dwell, the weld is the traverse, the retract (0.3 s) inside the last dwell.
# Forces (docs/fsw_model.md): axial about 1 kN (out of the plane, measured),
# in-plane about 70 N along the seam; the joints need at most about a quarter of
# their motor limit (the margin: docs/results.md). Loaded after robot.yaml.
/**:
  ros__parameters:
    scenario:
      name: fsw_aa6061_1mm
      duration_s: 0.0                 # 0: the whole path (dwells, ramps, traverse)
    path:
      line_origin_m: [0.45, -0.025]   # seam start, base_link
      line_direction: [0.0, 1.0]      # weld along +y
      length_m: 0.05
      speed_m_s: 0.008                # 480 mm/min
      ramp_s: 0.25
      dwell_s: 1.5                    # fsw.plunge_s + fsw.dwell_s; holds the retract too
      elbow: 1
    fsw:
      material: aa6061
      rotation_speed_rpm: 2000.0
      rotation_direction: ccw         # advancing side: +x, right of a +y weld
      shoulder_diameter_m: 0.006
      pin_diameter_m: 0.002
      pin_length_m: 0.0008
      sheet_thickness_m: 0.001
      plunge_depth_m: 0.00008         # shoulder heel 0.08 mm below the surface
      tilt_deg: 1.0
      plunge_s: 1.0
      dwell_s: 0.5
      retract_s: 0.3
/**/process_force:
  ros__parameters:
    process_model: fsw
# the visualizer draws the stock (milling) or the two sheets (fsw): the same process
/**/visualizer:
  ros__parameters:
    process_model: fsw
