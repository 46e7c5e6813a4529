"""ROS-free helpers of the node: the frame mailboxes of the policies (and StampPairer, which lives
with the frame admission in :mod:`cropweed_ros.pipeline.feeder`).

``latest`` keeps one pending frame (a newer one replaces it, the replaced one is dropped);
``lockstep`` keeps every frame in arrival order and never drops.
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Generic, TypeVar

from ..pipeline.feeder import StampPairer

__all__ = ["StampPairer", "Mailbox", "LatestMailbox", "QueueMailbox"]

T = TypeVar("T")


class Mailbox(Generic[T]):
    """Hand-over of frames from the callbacks to the worker thread."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._closed = False

    def put(self, item: T) -> T | None:
        """Add ``item``; returns an item that was dropped to make room (policy latest) or None."""
        raise NotImplementedError

    def get(self, timeout: float | None = None) -> T | None:
        """The next item, or None after ``timeout`` seconds or when closed."""
        raise NotImplementedError

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed


class LatestMailbox(Mailbox[T]):
    """One slot: the newest frame wins."""

    def __init__(self) -> None:
        super().__init__()
        self._item: T | None = None

    def put(self, item: T) -> T | None:
        with self._cond:
            old, self._item = self._item, item
            self._cond.notify()
            return old

    def get(self, timeout: float | None = None) -> T | None:
        with self._cond:
            if not self._cond.wait_for(lambda: self._item is not None or self._closed, timeout):
                return None
            item, self._item = self._item, None
            return item

    def __len__(self) -> int:
        return 0 if self._item is None else 1


class QueueMailbox(Mailbox[T]):
    """Unbounded FIFO: every frame, in order."""

    def __init__(self) -> None:
        super().__init__()
        self._items: deque[T] = deque()

    def put(self, item: T) -> T | None:
        with self._cond:
            self._items.append(item)
            self._cond.notify()
            return None

    def get(self, timeout: float | None = None) -> T | None:
        with self._cond:
            if not self._cond.wait_for(lambda: bool(self._items) or self._closed, timeout):
                return None
            return self._items.popleft() if self._items else None

    def __len__(self) -> int:
        return len(self._items)
