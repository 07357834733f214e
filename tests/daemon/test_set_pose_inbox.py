"""The set_pose inbox: parse within a budget, count everything, log once per period."""

from __future__ import annotations

from daemon.messages import MAX_SET_POSE_BYTES, SetPose, SetPoseInbox


def test_valid_message_is_accepted() -> None:
    inbox = SetPoseInbox()
    assert inbox.offer(b'{"heading_deg": 3}', 0.0) == SetPose(heading_deg=3.0)
    c = inbox.counters
    assert (c.received, c.accepted, c.rejected, c.rate_limited) == (1, 1, 0, 0)
    assert inbox.take_log(0.0) is None  # nothing to say


def test_flood_is_parsed_only_within_the_budget() -> None:
    inbox = SetPoseInbox(rate_hz=10.0, burst=10, log_period_s=10.0)
    for i in range(100_000):  # 100 000 messages in one second
        assert inbox.offer(b"garbage", i * 1e-5) is None
    c = inbox.counters
    assert c.received == 100_000
    assert c.rejected <= 10 + 10  # the burst plus one second at 10/s
    assert c.rejected + c.rate_limited == 100_000
    assert "set_pose is not JSON" in c.last_error


def test_budget_refills() -> None:
    inbox = SetPoseInbox(rate_hz=10.0, burst=2)
    assert [inbox.offer(b'{"heading_deg": 1}', 0.0) is not None for _ in range(3)] == [
        True, True, False]
    assert inbox.offer(b'{"heading_deg": 1}', 0.1) is not None  # one token after 0.1 s


def test_oversized_message_is_not_parsed() -> None:
    inbox = SetPoseInbox()
    big = b'{"heading_deg": 1' + b" " * MAX_SET_POSE_BYTES + b"}"
    assert inbox.offer(big, 0.0) is None
    assert inbox.counters.rejected == 1 and "bytes" in inbox.counters.last_error


def test_log_first_at_once_then_one_summary_per_period() -> None:
    inbox = SetPoseInbox(log_period_s=10.0)
    inbox.offer(b"x", 0.0)
    first = inbox.take_log(0.0)
    assert first is not None and first.startswith("set_pose rejected: set_pose is not JSON")
    lines = []
    for i in range(1, 2001):  # 20 s of 100 bad messages a second
        t = i * 0.01
        inbox.offer(b"x", t)
        line = inbox.take_log(t)
        if line is not None:
            lines.append(line)
    assert len(lines) == 2 and "more messages dropped since the last report" in lines[0]
    assert inbox.take_log(25.0) is None  # nothing new since the last line
    inbox.offer(b"x", 26.0)
    assert inbox.take_log(26.0) is None and inbox.take_log(30.1) is not None
