"""Client side of the planner protocol: send goals, read replies and status."""

from __future__ import annotations

import itertools
import logging
import os

import zenoh

from planner.errors import InvalidInputError
from service import messages

log = logging.getLogger(__name__)

_ids = itertools.count(1)


def new_request_id() -> str:
    """A request id unique within this process."""
    return f"{os.getpid()}-{next(_ids)}"


class PlannerClient:
    """Talk to a running planner service.

    Parameters
    ----------
    session : zenoh.Session
    prefix : str
        The service's key prefix, e.g. ``continuum/air-octor``.
    timeout : float
        Reply timeout (s).
    """

    def __init__(self, session: zenoh.Session, prefix: str, *, timeout: float = 10.0):
        self.session = session
        self.prefix = prefix
        self.timeout = timeout

    def request_raw(self, payload: bytes) -> dict:
        """Send any payload to ``<prefix>/plan`` and return the decoded reply."""
        replies = self.session.get(f"{self.prefix}/plan", payload=payload, timeout=self.timeout)
        for reply in replies:
            if reply.ok is not None:
                return messages.decode(reply.ok.payload.to_bytes())
            raise InvalidInputError(f"service replied with an error: {reply.err.payload.to_string()}")
        raise TimeoutError(f"no reply from {self.prefix}/plan within {self.timeout} s (is the service running?)")

    def reach(self, position, direction=None, *, execute: bool = False, request_id: str | None = None) -> dict:
        """Request a reach plan for a tip position (m) and optional tip direction."""
        goal = {"position": [float(v) for v in position]}
        if direction is not None:
            goal["direction"] = [float(v) for v in direction]
        request = {"id": request_id or new_request_id(), "kind": "reach", "goal": goal, "execute": execute}
        return self.request_raw(messages.encode(request))

    def status(self) -> dict:
        """Query ``<prefix>/status``."""
        for reply in self.session.get(f"{self.prefix}/status", timeout=self.timeout):
            if reply.ok is not None:
                return messages.decode(reply.ok.payload.to_bytes())
        raise TimeoutError(f"no reply from {self.prefix}/status within {self.timeout} s")
