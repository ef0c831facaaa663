"""
The run's own writers of ``flexjoint/run_state`` and ``flexjoint/parameter_changes``.

rclpy (Jazzy) gives a subscriber no publisher id: the message info of a sample
holds its timestamps and sequence numbers only (docs/decisions.md), so
a reader cannot tell the graph's writer from any other on the domain by the
sample. Each message of these two topics therefore carries, as its last YAML
line, ``mac: <hex>``: an HMAC-SHA256 of the text before it under a per-run key.

The key is made by ``flexjoint run`` and given to the processes of the run in
the environment variable ``FLEXJOINT_RUN_KEY`` (64 hex digits): not a
parameter (parameter services answer anyone on the domain) and not on any
topic, so a participant that reads every topic, run_info included, still
cannot sign. A node started without it (by hand, in a test) signs nothing and
accepts everything: today's messages, byte for byte.
"""

import hashlib
import hmac
import os
import secrets

ENV = 'FLEXJOINT_RUN_KEY'
KEY_BYTES = 32
MAC_PREFIX = 'mac: '


def new_key() -> str:
    """Return a fresh run key (hex), for ``FLEXJOINT_RUN_KEY``."""
    return secrets.token_hex(KEY_BYTES)


def parse_key(text: str) -> bytes:
    """Return the key of ``FLEXJOINT_RUN_KEY`` text; ValueError names the variable."""
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b''
    if len(key) != KEY_BYTES:
        raise ValueError(f'environment variable {ENV}: must be {2 * KEY_BYTES} hex digits '
                         '(flexjoint run makes one)')
    return key


def key_from_environment(environ=None):
    """Return this process's run key (bytes), None when unset or empty (nothing signed)."""
    text = (os.environ if environ is None else environ).get(ENV, '')
    return parse_key(text) if text else None


def _mac(body: str, key: bytes) -> str:
    return hmac.new(key, body.encode('utf-8'), hashlib.sha256).hexdigest()


def sign(body: str, key) -> str:
    """Return ``body`` (YAML text ending in a newline) with its ``mac:`` line; key None: as is."""
    if key is None:
        return body
    if not body.endswith('\n'):
        body += '\n'
    return f'{body}{MAC_PREFIX}{_mac(body, key)}\n'


def is_signed(text: str, key) -> bool:
    """Tell whether ``text`` was signed with ``key`` (key None: True, nothing is checked)."""
    if key is None:
        return True
    body, sep, last = text.rstrip('\n').rpartition('\n')
    if not last.startswith(MAC_PREFIX):
        return False
    return hmac.compare_digest(last[len(MAC_PREFIX):], _mac(body + sep, key))
