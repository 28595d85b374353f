"""`serve --record DIR --mcap`: the fleet's Foxglove channels (`foxglove_frames`) written to
`DIR/fleet.mcap` with the `mcap` package, so that a run opens in Foxglove afterwards with the
same topics and schemas as the live server. Chunks are flushed as they fill (1 MiB); `close`
writes the summary, without which a reader must scan the file."""

from __future__ import annotations

import threading
from pathlib import Path

from vitagloc.nodes.foxglove_frames import ChannelSpec, Frame

MCAP_NAME = "fleet.mcap"
PROFILE = ""  # no ROS profile: Foxglove's own schemas


def mcap_path(directory: str | Path) -> Path:
    """The MCAP file of a recording directory; a number is added rather than overwrite one."""
    d = Path(directory)
    path, n = d / MCAP_NAME, 1
    while path.exists():
        n += 1
        path = d / f"fleet.{n}.mcap"
    return path


class McapFile:
    """An outlet: frames into one MCAP file (thread-safe: the feed calls from Zenoh threads)."""

    def __init__(self, path: str | Path) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("wb")
        self._writer = Writer(self._fh)
        self._writer.start(profile=PROFILE, library="vitagloc")
        self._lock = threading.Lock()
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self.messages = 0
        self._closed = False

    def _channel(self, spec: ChannelSpec) -> int:
        cid = self._channels.get(spec.topic)
        if cid is None:
            key = (spec.schema_name, spec.schema_encoding)
            sid = self._schemas.get(key)
            if sid is None:
                sid = self._writer.register_schema(
                    spec.schema_name, spec.schema_encoding, spec.schema_data
                )
                self._schemas[key] = sid
            cid = self._writer.register_channel(spec.topic, spec.message_encoding, sid)
            self._channels[spec.topic] = cid
        return cid

    def __call__(self, frame: Frame) -> None:
        """Append one frame."""
        with self._lock:
            if self._closed:
                return
            self._sequence += 1
            self._writer.add_message(
                self._channel(frame.channel),
                log_time=frame.log_time,
                data=frame.data,
                publish_time=frame.log_time,
                sequence=self._sequence,
            )
            self.messages += 1

    def close(self) -> None:
        """Finish the file (summary and footer)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()  # type: ignore[no-untyped-call]  # mcap's is untyped
            self._fh.close()
