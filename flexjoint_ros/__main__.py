"""Run the `flexjoint` command as `python -m flexjoint_ros`."""

from flexjoint_ros.tools.cli import console_main

if __name__ == '__main__':
    console_main()
