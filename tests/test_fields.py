"""One validator for every settings type: the same value is refused the same way everywhere."""

import dataclasses
import math

import pytest

from cewrite_drake.errors import UserError
from cewrite_drake.learning.data import ParticleSettings
from cewrite_drake.learning.decode import DecodeSettings
from cewrite_drake.learning.encode import EncodeSettings
from cewrite_drake.numerics.fields import check_fields, integer, one_of, positive, real

SETTINGS = (EncodeSettings, DecodeSettings, ParticleSettings)


def _numeric_fields(cls):
    d = cls()
    return [(f.name, getattr(d, f.name)) for f in dataclasses.fields(cls)
            if type(getattr(d, f.name)) in (int, float)]


@pytest.mark.parametrize("cls", SETTINGS, ids=lambda c: c.__name__)
def test_every_numeric_field_refuses_nan_inf_text_and_bool_and_an_integer_field_a_float(cls):
    fields = _numeric_fields(cls)
    assert len(fields) >= 7
    for name, default in fields:
        bad = [math.nan, math.inf, -math.inf, "1", True] + ([float(default) + 0.5] if type(default) is int else [])
        for value in bad:
            with pytest.raises(UserError, match=f"^{name} must be .*, got {value!r}$"):
                cls(**{name: value})
        cls(**{name: default})  # and the default itself passes


def test_the_rules_in_words_and_at_their_bounds():
    assert integer(0).describe() == "a non-negative integer" and positive().describe() == "a positive finite number"
    assert real(0, 1, low_open=True).describe() == "a finite number in (0, 1]"
    assert integer(1, odd=True).describe() == "an odd integer >= 1"
    assert one_of("a", "b", optional=True).describe() == "one of a, b (or None)"
    r = real(0, 1, low_open=True)
    assert [r.accepts(v) for v in (0, 1e-300, 1, 1 + 1e-12)] == [False, True, True, False]
    assert [integer(1, odd=True).accepts(v) for v in (1, 2, 3, 3.0, -1)] == [True, False, True, False, False]
    assert one_of(True, False).accepts(True) and not one_of(True, False).accepts(1)


def test_a_value_given_for_a_name_is_checked_instead_of_the_attribute():
    with pytest.raises(ValueError, match="^window must be an odd integer >= 1, got 4$"):
        check_fields(object(), {"window": integer(1, odd=True)}, values={"window": 4}, error=ValueError)


def test_encode_settings_check_the_covariance_defaults_in_effect():
    """None means the precision model's default; a given value is checked as given."""
    assert EncodeSettings(covariance_window=None).covariance["window"] == 51
    with pytest.raises(UserError, match="covariance_window must be an odd integer >= 1, got 4"):
        EncodeSettings(covariance_window=4)
    with pytest.raises(UserError, match="initial_variance must be a positive finite number, got 0"):
        EncodeSettings(initial_variance=0)
