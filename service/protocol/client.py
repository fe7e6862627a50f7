"""Client side of the planner protocol: send goals, read replies and status."""

from __future__ import annotations

import itertools
import logging
import os
import time

import zenoh

from planner.environment import Environment
from planner.errors import InvalidInputError
from service.protocol import messages
from service.protocol.transport import JSON, environment_token, live_tokens

log = logging.getLogger(__name__)

_ids = itertools.count(1)


class NoServiceError(TimeoutError):
    """No planner service is alive on the prefix (no liveliness token), or it did not answer in time."""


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
        self.timeout = float(timeout)

    def alive(self, timeout: float = 1.0) -> bool:
        """Whether a service's liveliness token ``<prefix>/alive/<session>`` is visible (waits up to ``timeout`` s)."""
        return bool(live_tokens(self.session, f"{self.prefix}/alive/*", timeout=timeout))

    def _query(self, key: str, payload: bytes | None) -> dict:
        t0 = time.monotonic()
        replies = self.session.get(key, payload=payload, timeout=self.timeout)
        for reply in replies:
            if reply.ok is not None:
                return messages.decode(reply.ok.payload.to_bytes())
            raise InvalidInputError(f"service replied with an error: {reply.err.payload.to_string()}")
        waited = time.monotonic() - t0
        if not self.alive(timeout=min(1.0, self.timeout)):
            raise NoServiceError(
                f"no planner service on {self.prefix} (no liveliness token at {self.prefix}/alive/* after "
                f"{waited:.1f} s): is `continuum serve` running, with this prefix, and connected to this endpoint?"
            )
        raise NoServiceError(f"no reply from {key} within {waited:.1f} s although the service is alive (busy?)")

    def request_raw(self, payload: bytes) -> dict:
        """Send any payload to ``<prefix>/plan`` and return the decoded reply."""
        return self._query(f"{self.prefix}/plan", payload)

    def reach(
        self,
        position,
        direction=None,
        *,
        execute: bool = False,
        request_id: str | None = None,
        environment: Environment | None = None,
    ) -> dict:
        """Request a reach plan for a tip position (m) and optional tip direction; ``environment``: keep clear
        of this instead of the map in force (this request only)."""
        goal = {"position": [float(v) for v in position]}
        if direction is not None:
            goal["direction"] = [float(v) for v in direction]
        request = {
            "id": request_id or new_request_id(),
            "kind": "reach",
            "goal": goal,
            "execute": execute,
            "timeout": self.timeout,
        }
        if environment is not None:
            request["environment"] = environment.to_dict()
        return self.request_raw(messages.encode(request))

    def grasp(
        self,
        center,
        axis,
        radius: float,
        *,
        execute: bool = False,
        request_id: str | None = None,
        environment: Environment | None = None,
        **options,
    ) -> dict:
        """Request a whole-arm grasp of a cylinder: a point on its axis (m), the axis direction, its radius (m);
        ``options``: ``height``, ``clearance`` (m), ``max_wrap``, ``min_wrap`` (rad)."""
        obj = {"center": [float(v) for v in center], "axis": [float(v) for v in axis], "radius": float(radius)}
        obj.update({key: float(value) for key, value in options.items()})
        request = {
            "id": request_id or new_request_id(),
            "kind": "grasp",
            "object": obj,
            "execute": execute,
            "timeout": self.timeout,
        }
        if environment is not None:
            request["environment"] = environment.to_dict()
        return self.request_raw(messages.encode(request))

    def stop(self, *, request_id: str | None = None) -> dict:
        """Ask the service to brake the running motion to rest, within the limits."""
        request = {"id": request_id or new_request_id(), "kind": "stop", "timeout": self.timeout}
        return self.request_raw(messages.encode(request))

    def status(self) -> dict:
        """Query ``<prefix>/status``."""
        return self._query(f"{self.prefix}/status", None)

    def wait_for_controller(self, timeout: float = 10.0) -> dict:
        """Wait until the service follows a controller and holds a fresh, trusted state of it (what an
        execute request from rest needs); returns that status.

        Raises
        ------
        NoServiceError
            Not within ``timeout`` s (the message says what was missing).
        """
        deadline = time.monotonic() + timeout
        status = None
        while time.monotonic() < deadline:
            try:
                status = self.status()
            except NoServiceError:
                status = None
            if status is not None and _ready(status):
                return status
            time.sleep(0.02)
        if status is None:
            raise NoServiceError(f"no planner service answered on {self.prefix} within {timeout:g} s")
        why = status.get("state_fault") or (
            "no controller followed" if not status.get("controller") else "no fresh state from it"
        )
        raise NoServiceError(f"the service on {self.prefix} was not ready to execute within {timeout:g} s: {why}")


def _ready(status: dict) -> bool:
    age = status.get("measured_state_age")
    return bool(status.get("controller")) and age is not None and age < 0.25 and not status.get("state_fault")


class EnvironmentPublisher:
    """Publish the map of the robot's surroundings on ``<prefix>/environment`` and keep it in force.

    Declares the liveliness token ``<prefix>/environment/alive`` (while it lives the service trusts the
    map; when it goes, the map is stale), answers queries on the key with the map (a service that starts
    later fetches it) and puts every :meth:`update`. Use as a context manager, or call :meth:`close`.

    Parameters
    ----------
    session : zenoh.Session
    prefix : str
    environment : Environment
    """

    def __init__(self, session: zenoh.Session, prefix: str, environment: Environment):
        self.session = session
        self.key = f"{prefix}/environment"
        self._payload = self._encode(environment)
        self._queryable = session.declare_queryable(self.key, self._on_query)
        self._publisher = session.declare_publisher(self.key, encoding=JSON)
        self._token = session.liveliness().declare_token(environment_token(prefix))
        self._publisher.put(self._payload)

    @staticmethod
    def _encode(environment: Environment) -> bytes:
        if not isinstance(environment, Environment):
            raise InvalidInputError(f"environment: expected a planner.Environment, got {type(environment).__name__}")
        return messages.encode(environment.to_dict())

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(self.key, self._payload, encoding=JSON)
        except zenoh.ZError as exc:
            log.info("could not answer an environment query: %s", exc)

    def update(self, environment: Environment) -> None:
        """Publish a new map (it replaces the one in force once the service has checked it)."""
        self._payload = self._encode(environment)
        self._publisher.put(self._payload)

    def close(self) -> None:
        """Withdraw the liveliness token (the map goes stale) and undeclare everything."""
        for entity in (self._token, self._publisher, self._queryable):
            try:
                entity.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare: %s", exc)

    def __enter__(self) -> EnvironmentPublisher:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
