"""The watchers of the fleet as one node on one session: the live view, the Foxglove server,
the MCAP file and the ROS 2 publisher, each a sink of one FleetFeed (so every message is
decoded once), with the map from the service's `vitagloc/map` query (asked again every few
seconds until a service answers) or given by `serve`."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vitagloc.nodes.fleet_feed import FleetFeed, FleetSink, Marker, markers_of, query_map

if TYPE_CHECKING:
    import zenoh

MAP_RETRY = 3.0  # s between map queries while no service has answered one
LOOPBACK = ("127.0.0.1", "localhost", "::1", "[::1]")


@dataclass(frozen=True)
class OutputSettings:
    """Which outputs run: a port for the view and Foxglove, a file for MCAP, a ROS domain."""

    host: str = "127.0.0.1"
    view_port: int | None = None
    foxglove_port: int | None = None
    mcap: Path | None = None
    ros2_domain: int | None = None


def exposure_warning(what: str, host: str, port: int, who: str) -> str | None:
    """What a server listening beyond loopback must say at start (None on loopback)."""
    if host in LOOPBACK:
        return None
    return (
        f"vitagloc {who}: {what} listens on {host}:{port}: anyone who can reach that address "
        "sees every robot's pose, fixes and status (there is no login); listen on 127.0.0.1 "
        "and use an SSH tunnel to keep it private"
    )


class FleetOutputs:
    """Starts the outputs `settings` asks for on `session`; `close` stops them all."""

    def __init__(
        self,
        session: zenoh.Session,
        settings: OutputSettings,
        map_document: dict[str, Any] | None = None,
        ask_map: bool = True,
        who: str = "view",
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.session = session
        self.settings = settings
        self.who = who
        self.log = log or (lambda m: print(m, file=sys.stderr, flush=True))
        self.lines: list[str] = []  # what to print at start: addresses and warnings
        self._closers: list[Callable[[], None]] = []
        self._map_sinks: list[Callable[[list[Marker]], None]] = []
        self._stop = threading.Event()
        markers = markers_of(map_document) if map_document is not None else []
        sinks: list[FleetSink] = []
        self.view: Any = None
        self.mcap: Any = None
        self.foxglove: Any = None
        self.ros2: Any = None
        try:
            self._start(settings, markers, sinks)
            self.feed = FleetFeed(session, sinks, who=who, log=self.log)
            self._closers.insert(0, self.feed.close)
        except BaseException:
            self.close()
            raise
        self._map_thread = None
        if map_document is None and ask_map:
            self._map_thread = threading.Thread(target=self._ask_map, name="map", daemon=True)
            self._map_thread.start()

    def _start(self, s: OutputSettings, markers: list[Marker], sinks: list[FleetSink]) -> None:
        if s.view_port is not None:
            from vitagloc.nodes.fleet_state import FleetState
            from vitagloc.nodes.view_server import ViewServer

            state = FleetState(markers)
            self.view = ViewServer(state, s.host, s.view_port)
            self.view.start()
            self._closers.append(self.view.close)
            self._map_sinks.append(state.set_markers)
            sinks.append(state)
            self._say("the view", s.host, self.view.port)
            self.lines.append(f"vitagloc {self.who}: view at {self.view.url}")
        outlets: list[Any] = []
        if s.foxglove_port is not None:
            from vitagloc.nodes.foxglove_live import FoxgloveLive

            self.foxglove = FoxgloveLive(s.host, s.foxglove_port)
            self._closers.append(self.foxglove.close)
            outlets.append(self.foxglove)
            self._say("the Foxglove server", s.host, self.foxglove.port)
            self.lines.append(
                f"vitagloc {self.who}: Foxglove server at ws://{s.host}:{self.foxglove.port}"
            )
        if s.mcap is not None:
            from vitagloc.nodes.mcap_file import McapFile

            self.mcap = McapFile(s.mcap)
            self._closers.append(self.mcap.close)
            outlets.append(self.mcap)
            self.lines.append(f"vitagloc {self.who}: writing MCAP {s.mcap}")
        if outlets:
            from vitagloc.nodes.foxglove_frames import FoxgloveFrames

            frames = FoxgloveFrames(outlets, markers)
            self._map_sinks.append(frames.set_markers)
            sinks.append(frames)
        if s.ros2_domain is not None:
            from vitagloc.nodes.ros2_bridge import Ros2Bridge

            self.ros2 = Ros2Bridge(self.session, s.ros2_domain)
            self._closers.append(self.ros2.close)
            sinks.append(self.ros2)
            self.lines.append(
                f"vitagloc {self.who}: ROS 2 (rmw_zenoh) on domain {s.ros2_domain}: "
                "/<robot>/pose and /tf"
            )

    def _say(self, what: str, host: str, port: int) -> None:
        warning = exposure_warning(what, host, port, self.who)
        if warning:
            self.lines.append(warning)

    def _ask_map(self) -> None:
        while not self._stop.is_set():
            try:
                doc = query_map(self.session)
            except Exception as exc:  # a closed session at exit; anything else is logged
                if not self._stop.is_set():
                    self.log(f"vitagloc {self.who}: map query failed: {exc}")
                doc = None
            if doc is not None:
                markers = markers_of(doc)
                for set_markers in self._map_sinks:
                    set_markers(markers)
                return
            self._stop.wait(MAP_RETRY)

    def close(self) -> None:
        """Stop every output: the subscribers first, then the servers, then the files."""
        self._stop.set()
        for close in self._closers:
            try:
                close()
            except Exception as exc:  # one output failing to close must not keep the others
                self.log(f"vitagloc {self.who}: closing: {exc}")
        self._closers.clear()
        t = getattr(self, "_map_thread", None)
        if t is not None and t.is_alive():
            t.join(timeout=5)
