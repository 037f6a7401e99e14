"""pipeline.read_ahead: a stream produced by its own thread, in order, bounded, errors passed on."""

from __future__ import annotations

import threading
import time

import pytest

from pipeline.read_ahead import read_ahead


def test_items_come_in_order_and_the_producer_is_a_thread_of_its_own():
    producers = []

    def items():
        for i in range(50):
            producers.append(threading.current_thread())
            yield i

    assert list(read_ahead(items(), depth=3)) == list(range(50))
    assert producers and all(t is not threading.current_thread() for t in producers)


def test_the_producer_runs_at_most_depth_ahead():
    made = []

    def items():
        for i in range(100):
            made.append(i)
            yield i

    it = read_ahead(items(), depth=4)
    assert next(it) == 0
    time.sleep(0.3)
    # One in the consumer's hands, `depth` queued, one the producer holds waiting to queue.
    assert len(made) <= 1 + 4 + 1
    it.close()


def test_an_error_in_the_producer_is_raised_in_the_consumer():
    def items():
        yield 1
        raise ValueError("mask 2 is broken")

    it = read_ahead(items())
    assert next(it) == 1
    with pytest.raises(ValueError, match="mask 2 is broken"):
        next(it)


def test_leaving_early_stops_the_producer_and_closes_the_stream():
    closed = threading.Event()

    def items():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()

    it = read_ahead(items(), depth=2)
    assert [next(it) for _ in range(3)] == [0, 1, 2]
    it.close()  # joins the producer
    assert closed.is_set()
    assert not any(t.name == "walkcap-read-ahead" for t in threading.enumerate())
