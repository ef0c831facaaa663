"""
An independent checker passes our bags: ``pymcap-cli doctor`` (PyPI, pinned in requirements.txt).

The doctor checks an MCAP file against the container specification (records, CRCs,
indexes, summary offsets, statistics) with its own reader, none of ours. It runs on a
bag the real graph recorded (the session's 0.3 s run: the doctor reads every record in
Python, 12 s for the 0.7 s bag) and on the bag ``recover`` salvages from that recording
cut mid-chunk, as a killed recorder leaves it. Any finding of
severity error or warning fails, named.
"""

import json
from pathlib import Path
import subprocess
import sys

from flexjoint_ros.bag import recover

# beside this interpreter: the venv's console script, installed from requirements.txt
DOCTOR = Path(sys.executable).with_name('pymcap-cli')
FAILING = ('error', 'warning')


def doctor_findings(mcap_path: Path) -> list:
    """Run the doctor on ``mcap_path``; return its error and warning findings as lines."""
    assert DOCTOR.is_file(), f'{DOCTOR} is missing: make bootstrap installs requirements.txt'
    result = subprocess.run([str(DOCTOR), 'doctor', '--format', 'jsonl', str(mcap_path)],
                            capture_output=True, text=True, timeout=60)
    lines = [json.loads(line) for line in result.stdout.splitlines() if line.strip()]
    summary = [item for item in lines if item.get('type') == 'summary']
    assert len(summary) == 1, result.stdout[-2000:] + result.stderr[-2000:]
    bad = [f"{item['severity']} {item['code']} at byte {item['offset']}: {item['message']}"
           for item in lines if item.get('type') == 'finding'
           and item.get('severity') in FAILING]
    # the exit status agrees with the findings (1 on an error)
    assert (result.returncode != 0) == any(b.startswith('error') for b in bad), result
    assert summary[0]['messages'] > 0, summary
    return bad


def test_a_recorded_bag_passes_the_doctor(short_recorded_run):
    mcap_path, = short_recorded_run[0].glob('*.mcap')
    assert doctor_findings(mcap_path) == []


def test_a_recovered_bag_passes_the_doctor(short_recorded_run, tmp_path):
    mcap_path, = short_recorded_run[0].glob('*.mcap')
    cut = tmp_path / 'killed'
    cut.mkdir()
    data = mcap_path.read_bytes()
    # no summary, no footer, the last chunks cut: what a SIGKILL leaves (no metadata.yaml)
    (cut / mcap_path.name).write_bytes(data[:len(data) * 2 // 3])
    counts = recover(cut, tmp_path / 'recovered')
    assert sum(counts.values()) > 0
    recovered, = (tmp_path / 'recovered').glob('*.mcap')
    assert doctor_findings(recovered) == []
