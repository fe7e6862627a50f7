"""A user's zenoh configuration file, closed by default.

Zenoh fills whatever a file leaves out with its own defaults, and two of them open a process up: a file
without ``listen/endpoints`` listens on every interface (``tcp/[::]:0`` for a peer, ``tcp/[::]:7447`` for
a router), and one without ``scouting/multicast/enabled`` scouts (and answers scouts) by UDP multicast on
the local network. :func:`load_config_file` keeps everything the file sets and fills those two gaps with
the project's defaults instead, saying so in one INFO line each. It also deepens the real-time transmit
queue (:data:`REAL_TIME_QUEUE`) unless the file sets it. To tell a key the file sets from one it
leaves to zenoh, the file is read a second time as JSON5 (the format zenoh reads; the ``json5`` package).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import json5
import zenoh

from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

#: The transmit queue of zenoh's real-time priority (the setpoint stream's), in batches. Zenoh's default of 2
#: drops a setpoint under congestion control "drop" whenever its transmit task has been kept off a core for
#: about 4 ms, which a loaded machine does; 16 rides out 32 ms of a 500 Hz stream, and a link that takes
#: nothing for longer still loses setpoints rather than slowing the stream.
REAL_TIME_QUEUE = ("transport/link/tx/queue/size/real_time", 16)

#: The file types read. Zenoh also reads YAML, but its keys are not read here, so it is refused.
SUFFIXES = (".json5", ".json")


def is_set(tree: dict, key: str) -> bool:
    """Whether the parsed file ``tree`` sets ``key`` (slash-separated, as zenoh names it) to something not null.

    Parameters
    ----------
    tree : dict
        The file as parsed JSON5.
    key : str
        A zenoh configuration key such as ``"listen/endpoints"``.

    Returns
    -------
    bool
    """
    node = tree
    for part in key.split("/"):
        if not isinstance(node, dict) or node.get(part) is None:
            return False
        node = node[part]
    return True


def load_config_file(
    path: str, *, listen: list[str] | None, connect: list[str] | None = None, mode: str = "peer"
) -> zenoh.Config:
    """Load a zenoh configuration file, filling what it leaves out of listening and scouting.

    Parameters
    ----------
    path : str
        A ``.json5`` or ``.json`` zenoh configuration file.
    listen : list of str or None
        The endpoints the caller's role listens on by default (``continuum serve``: ``tcp/127.0.0.1:7447``;
        None or empty: nowhere). Used when the file sets no ``listen/endpoints`` and its mode is not client
        (a client listens nowhere by zenoh's own default).
    connect : list of str, optional
        Used when the file sets no ``connect/endpoints``; None leaves zenoh's default (nowhere).
    mode : str
        Used when the file sets no ``mode`` (zenoh's default is ``"peer"``).

    Returns
    -------
    zenoh.Config

    Raises
    ------
    InvalidInputError
        The file cannot be read, is not JSON5, or zenoh refuses it (the message names the file).

    Notes
    -----
    Gossip scouting is left as the file or zenoh sets it (on, as in the project's own configuration): it
    only tells the peers a session is connected to about each other's listening endpoints.
    """
    name = str(path)
    if Path(name).suffix.lower() not in SUFFIXES:
        raise InvalidInputError(
            f"{name}: a zenoh configuration file must be JSON5 (.json5 or .json): it is read to tell which "
            "settings it leaves out"
        )
    try:
        conf = zenoh.Config.from_file(name)
        with open(name, encoding="utf-8") as stream:
            tree = json5.load(stream)
    except (zenoh.ZError, OSError, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        raise InvalidInputError(f"{name}: cannot read zenoh configuration: {exc}") from None
    if not isinstance(tree, dict):
        raise InvalidInputError(f"{name}: a zenoh configuration is a JSON5 object, got {type(tree).__name__}")
    effective_mode = tree.get("mode") or mode
    added = []
    if not is_set(tree, "mode") and mode != "peer":
        added.append(("mode", mode, "zenoh's default is peer"))
    if not is_set(tree, "listen/endpoints") and effective_mode != "client":
        added.append(("listen/endpoints", list(listen or []), "zenoh's default listens on every interface"))
    if connect is not None and not is_set(tree, "connect/endpoints"):
        added.append(("connect/endpoints", list(connect), "the caller's default"))
    if not is_set(tree, "scouting/multicast/enabled"):
        added.append(("scouting/multicast/enabled", False, "zenoh's default scouts by multicast on the local network"))
    if not is_set(tree, REAL_TIME_QUEUE[0]):
        added.append((*REAL_TIME_QUEUE, "zenoh's default of 2 drops setpoints on a loaded machine"))
    for key, value, why in added:
        try:
            conf.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise InvalidInputError(f"{name}: cannot set {key} to {json.dumps(value)}: {exc}") from None
        log.info("zenoh configuration %s does not set %s: added %s (%s)", name, key, json.dumps(value), why)
    return conf
