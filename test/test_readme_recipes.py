"""
The README's live-replay recipe, run from the README's own text.

The fenced ``sh`` block after the ``live-replay recipe`` marker is run by bash
in a scratch directory holding ``.venv`` (this interpreter's environment) and
``config`` (the repository's), as if pasted at the repository root. Only the
domain is changed, to a free one, so that parallel runs cannot meet it.
"""

import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

from flexjoint_ros.bag import reader
from flexjoint_ros.ros import topics
from flexjoint_ros.tools.runner import free_domain_id

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[1]
MARKER = '<!-- live-replay recipe'


def recipe() -> str:
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    block = re.search(re.escape(MARKER) + r'.*?\n```sh\n(.*?)\n```', text, re.S)
    assert block, 'README.md: no live-replay recipe block'
    return block.group(1)


def test_live_replay_recipe_works_as_written(tmp_path):
    script = recipe()
    assert 'ROS_DOMAIN_ID=42' in script
    if not (Path(sys.prefix) / 'bin' / 'observer').exists():
        pytest.skip('the package is not installed in this environment (.venv/bin/observer)')
    (tmp_path / '.venv').symlink_to(sys.prefix)
    (tmp_path / 'config').symlink_to(REPO / 'config')
    lease = free_domain_id()
    env = {k: v for k, v in os.environ.items()
           if k not in ('ROS_DOMAIN_ID', 'FASTRTPS_DEFAULT_PROFILES_FILE')}
    env['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    try:
        result = subprocess.run(
            ['bash', '-e', '-c', script.replace('ROS_DOMAIN_ID=42',
                                                f'ROS_DOMAIN_ID={lease.domain}')],
            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=400)
    finally:
        lease.release()
    assert result.returncode == 0, result.stderr[-4000:]
    assert 'estimates received' in result.stderr
    live = reader.open_bag(tmp_path / 'bags' / 'short_live')
    played = reader.open_bag(tmp_path / 'bags' / 'short')
    n = played.counts['/' + topics.ENCODER_JOINT_STATES]
    for name in (topics.OBSERVER_JOINT_STATES, topics.ESTIMATED_WRENCH):
        assert live.counts['/' + name] == n
        assert live.counts['/recorded/' + name] == n
    assert 'a=1500' in result.stdout, result.stdout
