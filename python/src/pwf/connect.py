"""How a Python program reaches a rig: the same options as pwf's own
agents, from arguments or from the ``PWF_*`` environment variables that
``pwf rig up`` sets for a ``kind = "exec"`` agent (``docs/agent-contract.md``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import zenoh

from .envelope import PwfError, check_name

RIG_ENV = "PWF_RIG"
AGENT_ENV = "PWF_AGENT"
MODE_ENV = "PWF_MODE"
CONNECT_ENV = "PWF_CONNECT"
LISTEN_ENV = "PWF_LISTEN"
CONFIG_ENV = "PWF_CONFIG"
CFG_ENV = "PWF_CFG"

_MODES = ("peer", "client", "router")


@dataclass
class Connection:
    """A rig and how to reach it. Without endpoints or a config file the
    session is a peer with multicast scouting off: it finds nobody, which
    is what a test on one machine wants, not a silent search of the LAN."""

    rig: str = "lab1"
    mode: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config: str | None = None
    """A Zenoh config file (certificates, access control); the options
    above override its mode and endpoints."""
    cfg: list[str] = field(default_factory=list)
    """Zenoh config entries as ``KEY:VALUE`` (VALUE in JSON5), applied over
    the file and the options, as ``--cfg`` is in pwf and zenoh's tools."""

    def __post_init__(self) -> None:
        check_name("rig", self.rig)
        if self.mode is not None and self.mode not in _MODES:
            raise PwfError(f"mode {self.mode!r} is not peer, client or router")
        for entry in self.cfg:
            _split_cfg(entry)

    @classmethod
    def client_of(cls, endpoint: str, rig: str = "lab1") -> Connection:
        """A client of the router at ``endpoint``, such as ``tcp/127.0.0.1:7447``."""
        return cls(rig=rig, mode="client", connect=[endpoint])

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> Connection:
        """The connection ``pwf rig up`` hands an exec agent."""
        env = os.environ if environ is None else environ

        def listed(name: str) -> list[str]:
            return [e for e in env.get(name, "").split(",") if e]

        mode = env.get(MODE_ENV) or None
        if mode is not None and mode not in _MODES:
            raise PwfError(f"{MODE_ENV}={mode!r} is not peer, client or router")
        return cls(
            rig=env.get(RIG_ENV) or "lab1",
            mode=mode,
            connect=listed(CONNECT_ENV),
            listen=listed(LISTEN_ENV),
            config=env.get(CONFIG_ENV) or None,
            cfg=[e.strip() for e in env.get(CFG_ENV, "").splitlines() if e.strip()],
        )

    def zenoh_config(self) -> zenoh.Config:
        """The Zenoh config of a session on the rig."""
        if self.config:
            try:
                config = zenoh.Config.from_file(self.config)
            except Exception as e:
                raise PwfError(f"reading Zenoh config {self.config}: {e}") from None
        else:
            config = zenoh.Config()
            config.insert_json5("scouting/multicast/enabled", "false")
        if self.mode:
            config.insert_json5("mode", json.dumps(self.mode))
        if self.connect:
            config.insert_json5("connect/endpoints", json.dumps(self.connect))
        if self.listen:
            config.insert_json5("listen/endpoints", json.dumps(self.listen))
        for entry in self.cfg:
            key, value = _split_cfg(entry)
            try:
                config.insert_json5(key, value)
            except Exception as e:
                raise PwfError(f"Zenoh config {key} = {value}: {e}") from None
        # The advanced publishers' history and miss detection need timestamps.
        config.insert_json5("timestamping/enabled", "true")
        return config

    def open(self) -> zenoh.Session:
        """Opens a Zenoh session on the rig."""
        try:
            return zenoh.open(self.zenoh_config())
        except Exception as e:
            raise PwfError(f"opening a Zenoh session ({self.connect or 'no endpoints'}): {e}") from None


def _split_cfg(entry: str) -> tuple[str, str]:
    """A ``--cfg`` entry's key and value, divided at the first colon (keys
    are ``/``-separated names, which hold none)."""
    key, colon, value = entry.partition(":")
    if not colon or not key.strip() or not value.strip():
        raise PwfError(f"--cfg {entry!r} is not of the form KEY:VALUE")
    return key.strip(), value.strip()


def agent_name_from_env(default: str, environ: dict[str, str] | None = None) -> str:
    """The agent's name in the rig file (``PWF_AGENT``), else ``default``."""
    env = os.environ if environ is None else environ
    return env.get(AGENT_ENV) or default
