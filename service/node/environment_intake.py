"""Environment intake: the map of the robot's surroundings in force, and whether it can be trusted.

The model's environment (or the base plane) is in force until a map arrives on ``<prefix>/environment``.
A map is taken only while a publisher's liveliness token ``<prefix>/environment/alive`` is alive: a map
put with no live token is refused and counted, and the map in force stays (the service fetches the map
when a token appears, so a map put just before its token is not lost). A map from the topic stays in
force while its publisher's token lives: when it goes, the map is stale and plans that do not bring their
own environment are refused (a stale map is never used silently) until a publisher is back. A malformed
map is counted and logged and never replaces the one in force. Runs in zenoh's callbacks, so it never
raises.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from planner import InvalidInputError
from planner.clearance import check_base_clear
from planner.environment import Environment
from service.protocol import messages

log = logging.getLogger(__name__)


class StaleEnvironmentError(Exception):
    """The map from ``<prefix>/environment`` lost its publisher; no plan may use it."""


class EnvironmentIntake:
    """The environment plans use, from the model and the ``<prefix>/environment`` topic.

    Parameters
    ----------
    robot : Robot
    default : Environment
        In force until a map arrives (the model's environment, else the base plane).
    clock : callable
        ``time.monotonic`` by default.
    """

    def __init__(self, robot, default: Environment, *, clock: Callable[[], float] = time.monotonic):
        self.robot = robot
        self._clock = clock
        self._lock = threading.Lock()
        self._default = default
        self._map: tuple[float, Environment] | None = None  # (received at, map) from the topic
        self._publishers: set[str] = set()
        self._stale_since: float | None = None
        self._received = 0
        self._bad = 0
        self._unannounced = 0

    def on_payload(self, payload: bytes) -> None:
        """Take one ``<prefix>/environment`` payload (never raises)."""
        try:
            environment = messages.parse_environment(payload)
            check_base_clear(self.robot, environment)
        except (InvalidInputError, ValueError, OverflowError, RecursionError) as exc:
            with self._lock:
                self._bad += 1
                count = self._bad
            if count <= 10 or count % 1000 == 0:
                log.warning("dropped environment message #%d (the map in force stays): %s", count, exc)
            return
        with self._lock:
            if not self._publishers:
                self._unannounced += 1
                count = self._unannounced
            else:
                count = 0
                self._received += 1
                self._map = (self._clock(), environment)
        if count:
            if count <= 10 or count % 1000 == 0:
                log.warning(
                    "refused environment message #%d: no publisher's liveliness token is alive on "
                    "<prefix>/environment/alive (the map in force stays)",
                    count,
                )
            return
        log.info("environment map in force: %s", describe(environment))

    def on_liveliness(self, key: str, alive: bool) -> None:
        """A liveliness token of a map publisher appeared (``alive``) or went."""
        with self._lock:
            if alive:
                self._publishers.add(key)
                self._stale_since = None
            else:
                self._publishers.discard(key)
                if not self._publishers and self._map is not None:
                    self._stale_since = self._clock()
        log.info("environment publisher %s: %s", "present" if alive else "gone", key)

    def current(self) -> Environment:
        """The environment in force.

        Raises
        ------
        StaleEnvironmentError
            A map came from the topic and no publisher's liveliness token is alive.
        """
        with self._lock:
            if self._map is None:
                return self._default
            if not self._publishers:
                since = "" if self._stale_since is None else f" {self._clock() - self._stale_since:.1f} s ago"
                raise StaleEnvironmentError(
                    f"the environment map from the topic is stale: its publisher's liveliness token went{since}"
                )
            return self._map[1]

    def snapshot(self) -> dict:
        """For the status message: where the map in force comes from and what it holds."""
        with self._lock:
            if self._map is None:
                source, environment, age = "model", self._default, None
            else:
                source = "topic" if self._publishers else "stale"
                environment, age = self._map[1], self._clock() - self._map[0]
        return {
            "source": source,
            "obstacles": len(environment.obstacles),
            "mount": environment.mount is not None,
            "margin": environment.margin,
            "age": None if age is None else round(age, 3),
        }

    def counters(self) -> dict:
        """``environment`` (maps taken), ``bad_environment`` (malformed ones) and ``unannounced_environment``
        (refused: no publisher's token was alive)."""
        with self._lock:
            return {
                "environment": self._received,
                "bad_environment": self._bad,
                "unannounced_environment": self._unannounced,
            }


def describe(environment: Environment) -> str:
    """One line: how many obstacles of which kind, the mount and the margin."""
    kinds: dict[str, int] = {}
    for obstacle in environment.obstacles:
        kinds[obstacle.kind] = kinds.get(obstacle.kind, 0) + 1
    held = ", ".join(f"{n} {kind}{'s' * (n > 1)}" for kind, n in sorted(kinds.items())) or "no obstacles"
    mount = "a mount plane" if environment.mount is not None else "no mount plane"
    return f"{held}, {mount}, margin {environment.margin * 1e3:.0f} mm"
