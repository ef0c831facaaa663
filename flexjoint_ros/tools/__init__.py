"""Tools on top of the core, the bag package and the nodes: the ``flexjoint`` command."""
