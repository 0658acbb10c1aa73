"""The HTTP layer's answer memo (an LRU of bytes bounded by entries and bytes) and thread limits."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from api.http._memo import AnswerMemo


def test_keeps_computes_once_and_evicts_the_least_recent():
    memo, calls = AnswerMemo(max_entries=2, max_bytes=100), []

    def make(key):
        calls.append(key)
        return key.encode() * 3

    assert memo.get("a", lambda: make("a")) == b"aaa"
    assert memo.get("a", lambda: make("a")) == b"aaa"
    memo.get("b", lambda: make("b"))
    memo.get("a", lambda: make("a"))  # a is now the most recent
    memo.get("c", lambda: make("c"))  # evicts b
    memo.get("a", lambda: make("a"))
    memo.get("b", lambda: make("b"))
    assert calls == ["a", "b", "c", "b"]
    assert len(memo) == 2 and memo.nbytes == 6


def test_a_value_larger_than_the_bound_is_returned_not_kept():
    memo = AnswerMemo(max_entries=8, max_bytes=10)
    assert memo.get("big", lambda: b"x" * 11) == b"x" * 11
    assert len(memo) == 0 and memo.nbytes == 0


def test_an_error_is_not_kept():
    memo = AnswerMemo(max_entries=8, max_bytes=10)

    def fail():
        raise LookupError("gone")

    with pytest.raises(LookupError):
        memo.get("k", fail)
    assert memo.get("k", lambda: b"v") == b"v"


@pytest.mark.parametrize("entries, size", [(0, 1), (1, 0), (-1, 5)])
def test_bounds_must_be_positive(entries, size):
    with pytest.raises(ValueError, match="`max_entries` and `max_bytes` must be >= 1"):
        AnswerMemo(max_entries=entries, max_bytes=size)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 9), max_size=60),
       st.integers(1, 4), st.integers(1, 60))
def test_bounds_hold_and_answers_are_right_for_any_sequence(requests, entries, size):
    memo = AnswerMemo(max_entries=entries, max_bytes=size)
    for key in requests:
        value = bytes([key]) * (key + 1)  # a function of the key alone
        assert memo.get(key, lambda: value) == value
        assert len(memo) <= entries and memo.nbytes <= size
        assert memo.nbytes == sum(len(v) for v in memo._entries.values())


def test_a_thread_limit_is_one_limiter_per_event_loop():
    import asyncio

    from api.http._threads import ThreadLimit

    limit = ThreadLimit(2)

    async def twice():
        return limit.limiter(), limit.limiter()

    first, again = asyncio.run(twice())
    other, _ = asyncio.run(twice())
    assert first is again and first.total_tokens == 2
    assert other is not first
    with pytest.raises(ValueError, match="`tokens` must be >= 1, got 0"):
        ThreadLimit(0)
