"""Run the `flexjoint` command as `python -m flexjoint_ros`."""

import sys

from flexjoint_ros.tools.cli import main

if __name__ == '__main__':
    sys.exit(main())
