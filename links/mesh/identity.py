"""Member identities: one Ed25519 key pair per member, and the roster of public keys.

With a roster, every message is signed by its sender's own private key and checked
against the sender's public key (:mod:`links.mesh.wire`), so a member that holds the
mission key still cannot sign as another member. Files (all text):

- an identity file: the 32-byte Ed25519 private key (seed) as 64 hex digits; one per
  member, readable by that member's companion computer only;
- the roster file: a JSON object ``{"<member id>": "<64 hex digits of its public
  key>", ...}``, the same on every member and the ground station.

``cryptography`` (OpenSSL) does the signing; it is imported only when identities are used.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from links.mesh.errors import MeshConfigError
from links.mesh.keys import validate_node_id

SEED_BYTES = 32


def new_identity() -> bytes:
    """A fresh private key (its 32-byte seed) from the OS's random source."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    return Ed25519PrivateKey.generate().private_bytes_raw()


def private_key(seed: bytes) -> Any:
    """The Ed25519 private key of a 32-byte seed."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    if not isinstance(seed, bytes) or len(seed) != SEED_BYTES:
        raise MeshConfigError("identity", f"must be {SEED_BYTES} bytes")
    return Ed25519PrivateKey.from_private_bytes(seed)


def public_bytes(seed: bytes) -> bytes:
    """The 32-byte public key of a private key seed."""
    return private_key(seed).public_key().public_bytes_raw()


def roster_keys(roster: Mapping[int, bytes]) -> dict[int, Any]:
    """``{member: Ed25519 public key}`` from raw 32-byte public keys."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

    out = {}
    for member, raw in roster.items():
        validate_node_id(member, "roster")
        if not isinstance(raw, bytes) or len(raw) != 32:
            raise MeshConfigError(f"roster[{member}]", "a public key is 32 bytes")
        out[member] = Ed25519PublicKey.from_public_bytes(raw)
    return out


def make_identities(members: Iterable[int]) -> tuple[dict[int, bytes], dict[int, bytes]]:
    """Fresh ``({member: private seed}, {member: public key})`` for a formation."""
    seeds = {m: new_identity() for m in sorted(members)}
    return seeds, {m: public_bytes(s) for m, s in seeds.items()}


def roster_text(roster: Mapping[int, bytes]) -> str:
    """The roster file's content."""
    return json.dumps({str(m): k.hex() for m, k in sorted(roster.items())}, indent=1) + "\n"


def read_roster(path: Path) -> dict[int, bytes]:
    """A roster file; raises :class:`MeshConfigError` naming the file and what is wrong."""
    field = str(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MeshConfigError(field, f"cannot read the roster: {exc}") from None
    if not isinstance(doc, dict) or not doc:
        raise MeshConfigError(field, 'the roster must be a JSON object {"<id>": "<hex>"}')
    out = {}
    for k, v in doc.items():
        if not (isinstance(k, str) and k.isdigit() and isinstance(v, str)):
            raise MeshConfigError(field, f"entry {k!r}: want a member id and a hex key")
        try:
            raw = bytes.fromhex(v)
        except ValueError:
            raise MeshConfigError(field, f"entry {k}: the key is not hexadecimal") from None
        if len(raw) != 32:
            raise MeshConfigError(field, f"entry {k}: a public key is 32 bytes, got {len(raw)}")
        out[int(k)] = raw
    return out


def read_identity(path: Path) -> bytes:
    """An identity file's private seed (64 hex digits)."""
    field = str(path)
    try:
        raw = bytes.fromhex(path.read_text(encoding="ascii").strip())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MeshConfigError(field, f"cannot read the identity (64 hex digits): {exc}") from None
    if len(raw) != SEED_BYTES:
        raise MeshConfigError(field, f"an identity is {SEED_BYTES} bytes, got {len(raw)}")
    return raw
