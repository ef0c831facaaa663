# /**/visualizer: this node in any namespace (rcl matches a bare 'visualizer:' to /visualizer only)
/**/visualizer:
  ros__parameters:
    visualizer:
      rate_hz: 50.0                   # frames per second of sim time (a whole number of periods)
      force_scale_m_per_n: 0.001      # force arrows: 1 mm per N (60 N: 6 cm)
      trace_points: 2000              # tool trace: the last 2000 frames (40 s at 50 Hz)
