"""
``flexjoint certs DIR --hosts NAME=ADDRESS ...``: a run CA and one certificate per host.

With the ``openssl`` command (the venv has no ``cryptography``, and a dependency only to
call what every Linux host has was not worth it: docs/decisions.md). Keys are EC P-256,
unencrypted (a node starts unattended), mode 0600. Layout:

- ``DIR/ca/ca.key``: the CA's private key. It never leaves this machine: whoever holds
  it can admit a participant to every graph of this CA.
- ``DIR/NAME/``: what host NAME gets, and all it needs for ``flexjoint run --certs
  DIR/NAME``: ``ca.pem``, its ``cert.pem`` (CN NAME, subjectAltName its IP address,
  for TLS server and client) and ``key.pem``, and ``hosts.yaml`` (every host's name and
  address, and this host's name; ros/tls.py), and ``run.key``: the key every host's
  run_state and parameter_changes are signed with (ros/run_key.py), one for all hosts.
"""

import os
from pathlib import Path
import shutil
import subprocess
import tempfile

import yaml

from ..ros import run_key, tls

DEFAULT_DAYS = 30


def _openssl(*args, cwd: Path) -> None:
    result = subprocess.run(['openssl', *args], cwd=cwd, capture_output=True, text=True,
                            timeout=60)
    if result.returncode:
        last = (result.stderr.strip().splitlines() or ['no message'])[-1]
        raise ValueError(f'openssl {args[0]} failed: {last}')


def make_certs(directory, hosts, days: int = DEFAULT_DAYS) -> list:
    """
    Make a run CA and a certificate per host in ``directory`` (new); return the host dirs.

    ``hosts``: ``NAME=ADDRESS`` or ``ADDRESS`` strings (tls.parse_host). ValueError
    names what is wrong: a bad host, a duplicate, an existing directory, no openssl.
    """
    directory = Path(directory)
    parsed = [tls.parse_host(h) for h in hosts]
    if not parsed:
        raise ValueError('--hosts: name at least one host')
    for i, key in ((0, 'name'), (1, 'address')):
        values = [h[i] for h in parsed]
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            raise ValueError(f'--hosts: {key} {repeated[0]} given twice')
    if isinstance(days, bool) or not isinstance(days, int) or days < 1:
        raise ValueError(f'--days must be a whole number >= 1, got {days!r}')
    if directory.exists():
        raise ValueError(f'{directory} exists: certs makes a new CA in a new directory')
    if shutil.which('openssl') is None:
        raise ValueError('no `openssl` command: install OpenSSL (the package openssl)')
    directory.parent.mkdir(parents=True, exist_ok=True)
    # built beside, then renamed: a failure leaves no half-made CA
    work = Path(tempfile.mkdtemp(prefix='.flexjoint_certs_', dir=directory.parent)).resolve()
    try:
        ca = work / 'ca'
        ca.mkdir(mode=0o700)
        _openssl('req', '-x509', '-newkey', 'ec', '-pkeyopt', 'ec_paramgen_curve:prime256v1',
                 '-nodes', '-keyout', 'ca.key', '-out', 'ca.pem', '-days', str(days),
                 '-subj', '/CN=flexjoint run CA',
                 '-addext', 'basicConstraints=critical,CA:TRUE',
                 '-addext', 'keyUsage=critical,keyCertSign,cRLSign', cwd=ca)
        listing = {'hosts': [{'name': n, 'address': a} for n, a in parsed]}
        shared_key = run_key.new_key()
        for name, address in parsed:
            host = work / name
            host.mkdir(mode=0o700)
            (host / 'ext.cnf').write_text(
                'basicConstraints=critical,CA:FALSE\n'
                'keyUsage=critical,digitalSignature,keyAgreement\n'
                'extendedKeyUsage=serverAuth,clientAuth\n'
                f'subjectAltName=IP:{address}\n', encoding='ascii')
            _openssl('req', '-newkey', 'ec', '-pkeyopt', 'ec_paramgen_curve:prime256v1',
                     '-nodes', '-keyout', tls.KEY_FILE, '-out', 'host.csr',
                     '-subj', f'/CN={name}', cwd=host)
            _openssl('x509', '-req', '-in', 'host.csr', '-CA', str(ca / 'ca.pem'),
                     '-CAkey', str(ca / 'ca.key'), '-CAcreateserial', '-days', str(days),
                     '-extfile', 'ext.cnf', '-out', tls.CERT_FILE, cwd=host)
            for scrap in ('host.csr', 'ext.cnf'):
                (host / scrap).unlink()
            shutil.copyfile(ca / 'ca.pem', host / tls.CA_FILE)
            (host / tls.HOSTS_FILE).write_text(
                yaml.safe_dump(dict(listing, this=name), sort_keys=False), encoding='utf-8')
            (host / tls.RUN_KEY_FILE).write_text(shared_key + '\n', encoding='ascii')
        for path in [ca / 'ca.key'] + [work / name / f for name, _ in parsed
                                        for f in (tls.KEY_FILE, tls.RUN_KEY_FILE)]:
            os.chmod(path, 0o600)
        (ca / 'ca.srl').unlink(missing_ok=True)
        work.rename(directory)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return [directory / name for name, _ in parsed]
