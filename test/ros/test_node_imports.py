"""
A node process imports neither scipy nor matplotlib: start-up time every graph run pays.

Seven node processes start for each run; scipy.linalg, reached through ``core/bounds.py``
and ``core/kalman.py`` at module level, was about 0.3 s of a node's 0.6 s import
(docs/decisions.md, test time). The modules that need scipy import it where they use it.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

from flexjoint_ros.param_files import NODE_NAMES

REPO = Path(__file__).resolve().parents[2]
HEAVY = ('scipy', 'matplotlib')

# One interpreter: the HEAVY packages loaded after every node module, then after
# scipy.linalg as bounds.py imported it before (the probe's proof that it sees one).
PROBE = """
import importlib, json, sys
def heavy():
    return sorted({{n.split('.')[0] for n in sys.modules}} & set({heavy!r}))
for name in {nodes!r}:
    importlib.import_module('flexjoint_ros.nodes.' + name)
nodes = heavy()
import scipy.linalg
print(json.dumps([nodes, heavy()]))
"""


def test_no_node_module_imports_scipy_or_matplotlib():
    code = PROBE.format(nodes=list(NODE_NAMES), heavy=list(HEAVY))
    result = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                            text=True, timeout=120,
                            env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert result.returncode == 0, result.stderr[-3000:]
    after_nodes, after_scipy = json.loads(result.stdout.strip().splitlines()[-1])
    assert after_scipy == ['scipy']
    assert after_nodes == []
