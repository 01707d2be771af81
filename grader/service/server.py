"""How `grader serve` runs uvicorn: keep-alive and request-head time limits.

uvicorn has no time limit for reading a request head: a client that sends ``GET / HTTP/1.1``
and part of its headers, then nothing, holds the connection (and a file descriptor) for ever;
enough of them and the server cannot accept anyone. Its keep-alive timeout only starts after a
response. :class:`HeadTimeoutH11Protocol` closes a connection that has not sent a whole request
head within ``GRADER_HEADER_TIMEOUT`` seconds (default 10) of connecting or of its previous
response. A request whose head has arrived is the application's, however long it takes (a
``?wait=true`` upload waits up to GRADER_WAIT seconds).
"""

from __future__ import annotations

import asyncio
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from grader.settings import Settings

KEEP_ALIVE_S = 5  # an idle kept-alive connection is closed after this (uvicorn's own timer)
MAX_HEAD_BYTES = 16 * 1024  # a request head larger than this is refused (h11's incomplete-event cap)


class HeadTimeoutH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline for each request head."""

    head_timeout_s = 10.0

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._head_timer: asyncio.TimerHandle | None = None
        self._arm_head_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():  # the next request's head has the same deadline
            self._arm_head_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None
        super().connection_lost(exc)

    def _arm_head_timer(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
        self._head_timer = self.loop.call_later(self.head_timeout_s, self._head_timed_out)

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.transport.is_closing():
            return
        if self.cycle is not None and not self.cycle.response_complete:
            return  # a whole head arrived: the request is being answered (its end re-arms the timer)
        try:
            self.conn.send(h11.ConnectionClosed())
        except h11.LocalProtocolError:
            pass
        self.transport.close()


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """Keyword arguments for ``uvicorn.run`` beyond host and port."""
    protocol = type("HeadTimeoutH11Protocol", (HeadTimeoutH11Protocol,), {"head_timeout_s": settings.header_timeout_s})
    return {"http": protocol, "timeout_keep_alive": KEEP_ALIVE_S, "h11_max_incomplete_event_size": MAX_HEAD_BYTES}
