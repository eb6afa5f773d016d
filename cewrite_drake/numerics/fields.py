"""One way to check a settings dataclass's fields: integer, finite, in a range, one of a set.

Each settings type (:class:`~cewrite_drake.learning.encode.EncodeSettings`,
:class:`~cewrite_drake.learning.decode.DecodeSettings`, ...) states a :class:`Rule` per field
and calls :func:`check_fields` from ``__post_init__``; a value that breaks its rule is one
message, ``"<field> must be <rule>, got <value>"``. The same rules for every type: an integer
field refuses a float (``2.0``) and a bool, a number field refuses ``nan`` and ``inf``, text
where a number belongs is refused like any other wrong value (not a ``TypeError``).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Mapping

from ..errors import UserError


@dataclass(frozen=True)
class Rule:
    """What a field may hold (build one with :func:`integer`, :func:`real` or :func:`one_of`).

    Attributes:
        kind: ``"integer"``, ``"real"`` (a finite number) or ``"choice"``.
        low, high: the bounds (None: none); ``low_open``/``high_open``: excluded.
        odd: an odd integer only.
        choices: the allowed values of a ``"choice"``.
        optional: None is allowed too (the field then means "the default in effect").
    """

    kind: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    odd: bool = False
    choices: tuple = ()
    optional: bool = False

    def accepts(self, value) -> bool:
        if value is None:
            return self.optional
        if self.kind == "choice":
            return any(value == c and type(value) is type(c) for c in self.choices)
        if isinstance(value, bool):
            return False
        if self.kind == "integer":
            if not isinstance(value, numbers.Integral) or (self.odd and value % 2 != 1):
                return False
        elif not isinstance(value, numbers.Real) or not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def describe(self) -> str:
        """The rule in words, e.g. ``"a positive integer"``, ``"a number in (0, 1]"``."""
        if self.kind == "choice":
            return "one of " + ", ".join(map(str, self.choices)) + (" (or None)" if self.optional else "")
        noun = ("an odd integer" if self.odd else "an integer") if self.kind == "integer" else "a finite number"
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            where = f"{noun} in {'(' if self.low_open else '['}{lo:g}, {hi:g}{')' if self.high_open else ']'}"
        elif lo == 0:
            where = ("a positive " if self.low_open else "a non-negative ") + noun.split(" ", 1)[1]
        elif lo is not None:
            where = f"{noun} {'>' if self.low_open else '>='} {lo:g}"
        elif hi is not None:
            where = f"{noun} {'<' if self.high_open else '<='} {hi:g}"
        else:
            where = noun
        return where + (" (or None)" if self.optional else "")


def integer(low=None, high=None, *, odd: bool = False, optional: bool = False) -> Rule:
    """An integer (not a bool, not a float) in ``[low, high]``."""
    return Rule("integer", low, high, odd=odd, optional=optional)


def real(low=None, high=None, *, low_open: bool = False, high_open: bool = False, optional: bool = False) -> Rule:
    """A finite number (an integer is one too) between ``low`` and ``high``."""
    return Rule("real", low, high, low_open, high_open, optional=optional)


def positive(*, optional: bool = False) -> Rule:
    """A finite number > 0."""
    return real(0, low_open=True, optional=optional)


def non_negative(*, optional: bool = False) -> Rule:
    """A finite number >= 0."""
    return real(0, optional=optional)


def one_of(*choices, optional: bool = False) -> Rule:
    """One of ``choices`` (compared by value and type: ``True`` is not ``1``)."""
    return Rule("choice", choices=tuple(choices), optional=optional)


def check_fields(settings, rules: Mapping[str, Rule], *, values: Mapping | None = None, error=UserError) -> None:
    """Raise ``error`` (``"<field> must be <rule>, got <value>"``) for the first field of
    ``settings`` that breaks its rule in ``rules``, in their order; ``values`` gives the value
    of a name instead of ``settings``' attribute (a default resolved from None, say)."""
    for name, rule in rules.items():
        value = values[name] if values is not None and name in values else getattr(settings, name)
        if not rule.accepts(value):
            raise error(f"{name} must be {rule.describe()}, got {value!r}")
