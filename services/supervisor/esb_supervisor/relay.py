"""A TCP relay that delays every chunk by a fixed time in each direction: a link's distance, in user space.

This kernel has no `tc netem`, so a host's added delay (hosts[].link_delay_ms) is this relay inside its router's
process (esb_supervisor.router): the router connects to the relay on its own loopback, the relay to the hub's
router. Each direction is a thread that reads chunks and a thread that sends each one `delay_s` after it was
read, in order (a link's propagation delay, no jitter, no loss). Threads, not asyncio: asyncio's timers wait
in whole milliseconds (epoll), a 1 ms delay became 1-2 ms.
"""

from __future__ import annotations

import contextlib
import functools
import queue
import socket
import threading
import time

CONNECT_TIMEOUT_S = 2.0  # to the target, per connection: a link that is down fails the connection, not the relay
CHUNK_BYTES = 65536


class Relay:
    """Listens on 127.0.0.1:`port` (0: any free one) and forwards each connection to `target`, every chunk
    delayed by `delay_s` [s] each way. close() stops it and drops its connections."""

    def __init__(self, target: tuple[str, int], delay_s: float, port: int = 0) -> None:
        if not 0 <= delay_s <= 10:
            raise ValueError(f"a relay's delay is 0 to 10 s, got {delay_s!r}")
        self.target, self.delay_s = target, delay_s
        self._server = socket.create_server(("127.0.0.1", port))
        self.port: int = self._server.getsockname()[1]
        self._closed = threading.Event()
        self._sockets: list[socket.socket] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._accept, name="relay-accept", daemon=True).start()

    def endpoint(self, protocol: str = "tcp") -> str:
        """Its Zenoh endpoint: <protocol>/127.0.0.1:<port> (the protocol of the endpoint it stands in for)."""
        return f"{protocol}/127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
            except OSError:
                return  # closed
            try:
                upstream = socket.create_connection(self.target, timeout=CONNECT_TIMEOUT_S)
            except OSError:
                client.close()  # the target is unreachable (its link down, say): the connecting side retries
                continue
            upstream.settimeout(None)
            for s in (client, upstream):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._sockets += [client, upstream]
            pair = (client, upstream)
            ended = threading.Barrier(2, action=functools.partial(self._forget, pair))  # both senders done
            self._pipe(client, upstream, pair, ended)
            self._pipe(upstream, client, pair, ended)

    def _forget(self, pair: tuple[socket.socket, socket.socket]) -> None:
        with self._lock:
            for s in pair:
                if s in self._sockets:
                    self._sockets.remove(s)
                s.close()

    def _pipe(
        self,
        source: socket.socket,
        sink: socket.socket,
        pair: tuple[socket.socket, socket.socket],
        ended: threading.Barrier,
    ) -> None:
        chunks: queue.SimpleQueue[tuple[float, bytes] | None] = queue.SimpleQueue()

        def read() -> None:
            try:
                while data := source.recv(CHUNK_BYTES):
                    chunks.put((time.monotonic() + self.delay_s, data))
            except OSError:
                pass
            chunks.put(None)

        def send() -> None:
            try:
                while (item := chunks.get()) is not None:
                    due, data = item
                    if (wait := due - time.monotonic()) > 0:
                        time.sleep(wait)
                    sink.sendall(data)
            except OSError:
                pass
            for s in pair:  # one direction ended: the connection ends, both ways
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(threading.BrokenBarrierError):
                ended.wait()

        threading.Thread(target=read, name="relay-read", daemon=True).start()
        threading.Thread(target=send, name="relay-send", daemon=True).start()

    def close(self) -> None:
        self._closed.set()
        with contextlib.suppress(OSError):
            # a close() alone leaves it listening while the accepting thread is in accept(): shutdown wakes it
            self._server.shutdown(socket.SHUT_RDWR)
        self._server.close()
        with self._lock:
            for s in self._sockets:  # their threads end, and close them (_forget)
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)


def tcp_address(endpoint: str) -> tuple[str, int]:
    """(host, port) of a Zenoh endpoint over TCP, tcp/HOST:PORT or ws/HOST:PORT; ValueError for any other."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto not in ("tcp", "ws") or not host or not port.isdigit():
        raise ValueError(f"a link delay needs a TCP endpoint tcp/HOST:PORT (or ws/), got {endpoint!r}")
    return host.strip("[]"), int(port)
