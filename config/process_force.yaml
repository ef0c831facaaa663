process_force:
  ros__parameters:
    process_model: milling            # milling | none (friction stir welding: later)
