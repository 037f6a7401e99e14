"""pipeline.threads: a library's thread count set for a block and restored after."""

from __future__ import annotations

import pytest

from pipeline.threads import pool_threads


class _Pool:
    def __init__(self, count: int) -> None:
        self.count = count
        self.calls: list[int] = []

    def get(self) -> int:
        return self.count

    def set(self, count: int) -> None:
        self.calls.append(count)
        self.count = count


def test_the_count_holds_inside_the_block_and_is_restored_even_on_error():
    pool = _Pool(4)
    with pool_threads(pool.get, pool.set, 1):
        assert pool.count == 1
    assert pool.count == 4
    with pytest.raises(RuntimeError), pool_threads(pool.get, pool.set, 2):
        raise RuntimeError("inside")
    assert pool.count == 4 and pool.calls == [1, 4, 2, 4]


def test_zero_leaves_the_pool_alone():
    pool = _Pool(3)
    with pool_threads(pool.get, pool.set, 0):
        assert pool.count == 3
    assert pool.calls == []
