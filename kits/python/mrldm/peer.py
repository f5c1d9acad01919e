"""``Peer``: what ``Host`` (shared memory) and ``RemoteHost`` (zenoh) share:
a random session id, ``with`` support, stamping each snapshot with the
protocol version and the session, and waiting until the deadline for the
response to this step (stale and foreign responses are not it)."""

from __future__ import annotations

import os
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Self, TypeVar

from .wire import PROTOCOL_VERSION, ResponseHeader, SnapshotHeader, Timeout

T = TypeVar("T")


class Peer(ABC):
    """A host's end of the wire, whatever carries it."""

    def __init__(self) -> None:
        # The session id every snapshot carries: a response is this peer's
        # only when it echoes it (and the snapshot's sequence).
        self.session = int.from_bytes(os.urandom(8), "little")

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @abstractmethod
    def close(self) -> None:
        """Releases the connection; closing twice is fine."""

    def _stamp(self, header: SnapshotHeader) -> None:
        """Sets the header's protocol version and this peer's session."""
        header.protocol_version = PROTOCOL_VERSION
        header.session = self.session

    def _answers(self, response: ResponseHeader, header: SnapshotHeader) -> bool:
        """Whether ``response`` answers ``header``, sent by this peer."""
        return bool(response.session == self.session and response.sequence == header.sequence)

    @staticmethod
    def _until(deadline_s: float, poll: Callable[[], T | None], pause: bool = False) -> T:
        """Calls ``poll`` until it returns something, or raises ``Timeout``
        once ``deadline_s`` has passed; ``pause`` yields the CPU between
        polls (for a transport whose receiving runs on other threads)."""
        end = time.monotonic() + deadline_s
        while True:
            got = poll()
            if got is not None:
                return got
            if time.monotonic() >= end:
                raise Timeout()
            if pause:
                time.sleep(0)
