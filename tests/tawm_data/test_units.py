import pytest

from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms, parse_time, steps_of


@pytest.mark.parametrize(("text", "seconds"), [("0.5ms", 0.0005), ("12.5ms", 0.0125), ("0.01s", 0.01), ("1e-3s", 0.001)])
def test_parse_time_with_units(text, seconds):
    assert parse_time(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["0.5", "12", "ms", "5 min", ""])
def test_bare_or_bad_numbers_are_refused_showing_both_forms(text):
    with pytest.raises(UserError, match=r"'12\.5ms' or '0\.0125s'"):
        parse_time(text)


def test_steps_of_multiple_and_refusal_names_neighbours():
    assert steps_of(0.0125, 0.0005) == 25
    with pytest.raises(UserError, match="12ms or 12.5ms"):
        steps_of(0.0123, 0.0005)
    assert format_ms(0.0025) == "2.5ms"


def test_negative_and_zero_times_are_refused_by_name():
    with pytest.raises(UserError, match="negative"):
        parse_time("-5ms")
    with pytest.raises(UserError, match="must be positive"):
        steps_of(0.0, 0.0005)
