"""Iterate a stream that a thread of its own produces ahead of the consumer.

The capture stages read their frames and walker masks as streams: the mask video's decoding
(FFmpeg) and the frame cache's reads run without the GIL, so a producer thread overlaps them
with the stage's numerical work on the other core instead of adding them to it.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator


def read_ahead(items: Iterable, depth: int = 8, name: str = "walkcap-read-ahead") -> Iterator:
    """`items`, produced by a thread of their own at most `depth` ahead of the consumer.

    Memory stays `depth` items; an error in the producer is raised here, in the consumer's
    thread; leaving early (or closing the generator) stops the producer and closes `items`.
    """
    out: queue.Queue = queue.Queue(depth)
    stop = threading.Event()
    end = object()

    def put(entry) -> bool:
        while not stop.is_set():
            try:
                out.put(entry, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        it = iter(items)
        try:
            for item in it:
                if not put((item, None)):
                    return
            put((end, None))
        except BaseException as err:  # noqa: BLE001 (any error: raised in the consumer's thread)
            put((end, err))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=produce, name=name, daemon=True)
    thread.start()
    try:
        while True:
            item, err = out.get()
            if err is not None:
                raise err
            if item is end:
                return
            yield item
    finally:
        stop.set()
        thread.join()


__all__ = ["read_ahead"]
