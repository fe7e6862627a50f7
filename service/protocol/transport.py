"""Zenoh session set-up shared by the service, the controller simulator, the client and the router."""

from __future__ import annotations

import json
import logging

import zenoh

from planner.errors import InvalidInputError
from service.protocol.zenoh_file import REAL_TIME_QUEUE, load_config_file

log = logging.getLogger(__name__)

#: Where ``continuum serve`` listens by default: loopback, no router needed.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: Zenoh session modes.
MODES = ("peer", "client", "router")
#: The encoding of every message the product puts or replies.
JSON = zenoh.Encoding.APPLICATION_JSON


def default_prefix(robot_name: str) -> str:
    """Key prefix of a robot: ``continuum/<robot>``."""
    return f"continuum/{robot_name}"


def service_token(prefix: str, session_id: str) -> str:
    """The liveliness token of one service session: ``<prefix>/alive/<session id>``."""
    return f"{prefix}/alive/{session_id}"


def environment_token(prefix: str) -> str:
    """The liveliness token an environment map's publisher declares: ``<prefix>/environment/alive``."""
    return f"{prefix}/environment/alive"


def controller_token(prefix: str, controller_id: str) -> str:
    """The liveliness token a controller declares: ``<prefix>/controller/alive/<controller id>``.

    The id (its zenoh session id, say) names the controller in its state messages and the service
    names it in every setpoint it streams to it.
    """
    return f"{prefix}/controller/alive/{controller_id}"


def controller_tokens(prefix: str) -> str:
    """The key expression of every controller's liveliness token: ``<prefix>/controller/alive/*``."""
    return f"{prefix}/controller/alive/*"


def last_chunk(key: str) -> str:
    """The last chunk of a key: the session or controller id of a liveliness token."""
    return key.rsplit("/", 1)[-1]


def make_config(
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: str | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    """Zenoh configuration.

    Parameters
    ----------
    listen, connect : list of str, optional
        Endpoints to listen on and connect to (none by default).
    config_file : str, optional
        The user's own zenoh configuration (JSON5: router, TLS, access control). Everything it sets is
        kept; ``listen``, ``connect`` and ``mode`` are then the defaults for what it leaves out, and it
        is closed by default: a file that sets no listen endpoints listens on ``listen`` (nowhere if
        None) instead of zenoh's every interface, and one that does not set multicast scouting has it
        off, each said in one INFO line (see :func:`service.protocol.zenoh_file.load_config_file`).
    mode : str
        ``"peer"`` (default), ``"client"`` (talks through the peer or router it connects to) or ``"router"``.

    Returns
    -------
    zenoh.Config
        Without ``config_file``: ``mode``, multicast scouting off, exactly the given endpoints, and the
        real-time transmit queue :data:`~service.protocol.zenoh_file.REAL_TIME_QUEUE` deep.

    Raises
    ------
    InvalidInputError
        An unknown mode, a client asked to listen, a bad endpoint, or a file that cannot be read (named).
    """
    if mode not in MODES:
        raise InvalidInputError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if config_file:
        return load_config_file(config_file, listen=listen, connect=connect, mode=mode)
    if mode == "client" and listen:
        raise InvalidInputError("listen: a client session does not listen; connect it to a peer or a router")
    conf = zenoh.Config()
    try:
        conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
        conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
        conf.insert_json5(REAL_TIME_QUEUE[0], json.dumps(REAL_TIME_QUEUE[1]))
    except zenoh.ZError as exc:
        raise InvalidInputError(f"zenoh endpoints: {exc}") from None
    return conf


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """Open a zenoh session, turning configuration errors into InvalidInputError."""
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise InvalidInputError(f"cannot open zenoh session: {exc}") from None


def live_tokens(session: zenoh.Session, key: str, timeout: float = 1.0) -> list[str]:
    """The keys of the liveliness tokens alive on ``key`` (a key expression), waiting up to ``timeout`` s."""
    found = []
    for reply in session.liveliness().get(key, timeout=timeout):
        if reply.ok is not None:
            found.append(str(reply.ok.key_expr))
    return found
