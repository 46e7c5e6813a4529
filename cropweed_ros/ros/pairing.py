"""ROS-free helpers of the node: pairing two streams by stamp, and the frame mailboxes of the policies.

``latest`` keeps one pending frame (a newer one replaces it, the replaced one is dropped);
``lockstep`` keeps every frame in arrival order and never drops.
"""
from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["StampPairer", "Mailbox", "LatestMailbox", "QueueMailbox"]

A = TypeVar("A")
B = TypeVar("B")
T = TypeVar("T")


class StampPairer(Generic[A, B]):
    """Pairs items of stream A and B whose stamps differ by at most ``tolerance`` seconds.

    ``add_a``/``add_b`` return ``(a, b)`` when the new item completes a pair, else None. Unpaired
    items older than a completed pair can no longer pair; they are discarded and reported through
    ``on_discard(stream, stamp)``. At most ``depth`` unpaired items per stream are kept.
    """

    def __init__(self, tolerance: float, depth: int = 10,
                 on_discard: Callable[[str, float], None] | None = None) -> None:
        self.tolerance = float(tolerance)
        self._a: deque[tuple[float, A]] = deque()
        self._b: deque[tuple[float, B]] = deque()
        self._depth = depth
        self._on_discard = on_discard or (lambda stream, stamp: None)

    def _push(self, q: deque, name: str, stamp: float, item: object) -> None:
        q.append((stamp, item))
        while len(q) > self._depth:
            self._on_discard(name, q.popleft()[0])

    def _match(self, other: deque, stamp: float) -> int | None:
        best, best_dt = None, self.tolerance
        for i, (s, _) in enumerate(other):
            dt = abs(s - stamp)
            if dt <= best_dt:
                best, best_dt = i, dt
        return best

    def _prune(self, q: deque, name: str, upto: float) -> None:
        while q and q[0][0] < upto - self.tolerance:
            self._on_discard(name, q.popleft()[0])

    def add_a(self, stamp: float, item: A) -> tuple[A, B] | None:
        i = self._match(self._b, stamp)
        if i is None:
            self._push(self._a, "a", stamp, item)
            return None
        _, b = self._b[i]
        del self._b[i]
        self._prune(self._a, "a", stamp)
        self._prune(self._b, "b", stamp)
        return item, b

    def add_b(self, stamp: float, item: B) -> tuple[A, B] | None:
        i = self._match(self._a, stamp)
        if i is None:
            self._push(self._b, "b", stamp, item)
            return None
        _, a = self._a[i]
        del self._a[i]
        self._prune(self._a, "a", stamp)
        self._prune(self._b, "b", stamp)
        return a, item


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
