"""The node's configuration file (``parallax node --config NODE.toml``: flat TOML with the
keys of the command's options, paths relative to the file) and its mission key (a file
or ``$PARALLAX_MISSION_KEY``: hexadecimal, at least 16 bytes). Errors name the field."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from planner.config.reader import Table, parse_toml, read_text
from planner.errors import ScenarioError

KEY_ENV = "PARALLAX_MISSION_KEY"

CONFIG_KEYS = {
    "scenario": "str",
    "id": "int",
    "listen": "strs",
    "connect": "strs",
    "vehicle": "str",
    "backend": "str",
    "altitude_frame": "str",
    "position_source": "str",
    "key_file": "str",
    "identity": "str",
    "roster": "str",
    "state_dir": "str",
    "objective": "str",
    "link_loss": "float",
    "seed": "int",
    "join_timeout_s": "float",
    "round_timeout_s": "float",
    "peer_timeout_s": "float",
    "round_period_s": "float",
    "max_rounds": "int",
    "zenoh_config_file": "str",
    "allow_non_loopback": "bool",
    "insecure": "bool",
    "ready_timeout_s": "float",
    "source_system": "int",
    "source_component": "int",
    "heading": "str",
    "boresight_deg": "float",
    "log_format": "str",
    "start_missions": "bool",
}


def read_node_config(path: Path) -> dict[str, Any]:
    """A node configuration file: flat TOML with the keys of ``parallax node``'s options."""
    where = str(path)
    table = Table(parse_toml(read_text(path, "node configuration"), where), "")
    out = {key: table.get(key, kind) for key, kind in CONFIG_KEYS.items() if table.has(key)}
    table.done()
    base = path.parent
    for key in ("scenario", "key_file", "identity", "roster", "state_dir", "zenoh_config_file"):
        if key in out:
            out[key] = (base / out[key]).resolve()
    return out


def read_key(path: Path | None) -> bytes | None:
    """The mission key from a file or the environment: hex text, at least 16 bytes."""
    text = None
    field = f"${KEY_ENV}"
    if path is not None:
        field = str(path)
        try:
            text = path.read_text(encoding="ascii").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(field, f"cannot read the mission key: {exc}") from None
    elif os.environ.get(KEY_ENV):
        text = os.environ[KEY_ENV].strip()
    if text is None:
        return None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ScenarioError(field, "the mission key must be hexadecimal") from None
    if len(key) < 16:
        raise ScenarioError(field, f"the mission key must be ≥ 16 bytes, got {len(key)}")
    return key
