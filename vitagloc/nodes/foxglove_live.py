"""`serve --foxglove PORT`: a Foxglove WebSocket server (foxglove-sdk) with the fleet's channels
(`foxglove_frames`), so that Foxglove's app shows the fleet with no plugin: open a connection
to ws://HOST:PORT in Foxglove."""

from __future__ import annotations

import threading
from typing import Any

from vitagloc.nodes.foxglove_frames import ChannelSpec, Frame


class FoxgloveLive:
    """An outlet: frames onto foxglove-sdk channels of its own context, served on a port."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "vitagloc") -> None:
        import foxglove

        self._fox = foxglove
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        self.port = int(self.server.port)
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()

    def _channel(self, spec: ChannelSpec) -> Any:
        ch = self._channels.get(spec.topic)
        if ch is None:
            with self._lock:
                ch = self._channels.get(spec.topic)
                if ch is None:
                    schema = self._fox.Schema(
                        name=spec.schema_name, encoding=spec.schema_encoding, data=spec.schema_data
                    )
                    ch = self._fox.Channel(
                        spec.topic,
                        schema=schema,
                        message_encoding=spec.message_encoding,
                        context=self.context,
                    )
                    self._channels[spec.topic] = ch
        return ch

    def __call__(self, frame: Frame) -> None:
        """Log one frame on its channel (to every connected Foxglove client)."""
        self._channel(frame.channel).log(frame.data, log_time=frame.log_time)

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()
