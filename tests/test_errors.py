"""errors.cut: a user's value as a short, printable piece of a message."""

from __future__ import annotations

from ilc_pin.errors import ECHO_LIMIT, cut


def test_a_short_value_is_echoed_whole() -> None:
    assert cut("feedback.Kp") == "feedback.Kp"
    assert cut(1.5) == "1.5"


def test_a_long_value_keeps_its_ends_and_says_its_length() -> None:
    text = "start" + "x" * 10_000 + "end"
    out = cut(text)
    assert len(out) < ECHO_LIMIT + 40
    assert out.startswith("start") and "end (10008 characters)" in out


def test_control_characters_are_escaped_so_a_message_stays_one_line() -> None:
    out = cut("\0" * 10_000)
    assert "\0" not in out and "\\x00" in out and "(10000 characters)" in out
    assert len(out) < ECHO_LIMIT + 40
    assert cut("a\nb") == "a\\nb"
