"""What every vitagloc node on Zenoh shares: one robot's keys, a status message published at a
period, a liveliness token `vitagloc/alive/<kind>/<robot>` while it runs, a rate-limited log, a
stop flag, and the publishers and subscribers it must undeclare.

A node says what its status holds (`status`) and runs its own loop; the loop calls
`publish_status_if_due` and ends when `stopped`. `close` undeclares everything the node
declared through `publisher` and `subscriber`.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

from vitagloc.wire import alive_key, encode_status, key

if TYPE_CHECKING:
    import zenoh


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class Node:
    """Base of the Zenoh nodes (the smoothing service, the camera node)."""

    kind: ClassVar[str]  # the status message's "node" field, and the log's prefix

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        status_period: float = 1.0,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.session = session
        self.robot = robot
        self.status_period = status_period
        self.log = log or _stderr
        self._stop = threading.Event()
        self._declared: list[Any] = []
        self._data: list[zenoh.Publisher] = []
        self._last_status = 0.0
        self._last_warn: dict[str, float] = {}
        self._status_pub = self._declare(session.declare_publisher(key(robot, "status")))
        self._declare(session.liveliness().declare_token(alive_key(self.kind, robot)))

    def _declare(self, entity: Any) -> Any:
        self._declared.append(entity)
        return entity

    def publisher(self, stream: str) -> zenoh.Publisher:
        """A reliable publisher on this robot's `stream` (it blocks rather than drop)."""
        import zenoh

        pub = self.session.declare_publisher(
            key(self.robot, stream), congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._data.append(pub)
        return self._declare(pub)  # type: ignore[no-any-return]  # _declare hands back its argument

    def publishers(self) -> list[zenoh.Publisher]:
        """The data publishers this node declared through `publisher` (not its status)."""
        return list(self._data)

    def subscriber(self, stream: str, callback: Callable[[zenoh.Sample], None]) -> None:
        """Subscribe to this robot's `stream`; `callback` runs on a Zenoh thread."""
        self._declare(self.session.declare_subscriber(key(self.robot, stream), callback))

    def status(self) -> dict[str, Any]:
        """The status message's fields; nodes add their counters to these."""
        return {"node": self.kind, "robot": self.robot}

    def publish_status(self) -> None:
        """Publish the status message now."""
        self._last_status = time.monotonic()
        self._status_pub.put(encode_status(self.status()))

    def publish_status_if_due(self) -> None:
        """Publish the status message if `status_period` has passed since the last one."""
        if time.monotonic() - self._last_status >= self.status_period:
            self.publish_status()

    def warn(self, what: str, message: str, count: int) -> None:
        """Log `message` at most once a second per `what` (a flood must not flood the log)."""
        now = time.monotonic()
        if now - self._last_warn.get(what, -1e9) >= 1.0:
            self._last_warn[what] = now
            self.log(f"vitagloc {self.kind}: {message} ({count} so far)")

    @property
    def stopped(self) -> bool:
        """Whether `stop` was called."""
        return self._stop.is_set()

    def stop(self) -> None:
        """Ask the node's loop to end (thread-safe)."""
        self._stop.set()

    def close(self) -> None:
        """Undeclare everything this node declared, newest first."""
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared.clear()
