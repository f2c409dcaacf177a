"""The one exception of the planning core, how its messages show values, one check."""

import math
from reprlib import Repr

import numpy as np


class PlanningError(ValueError):
    """A movement request that cannot be planned; the message names why."""


# A refusal states its rule first and then the offending value, shortened
# so that a message stays readable (a few hundred characters) whatever the
# size of the request: long sequences keep their first and last items.
_SHORT = Repr()
_SHORT.maxlevel = 3
_SHORT.maxstring = _SHORT.maxother = 60
_SHORT.fillvalue = '...'
MAX_SHOWN = 160


def shown(value):
    """
    Return a bounded text of ``value`` (at most MAX_SHOWN characters) for a message.

    Arrays are shown as lists. Long sequences are elided in the middle with
    their length given, e.g. ``[0.1, 0.2, 0.3, ..., 0.9] (10000 items)``.
    """
    try:
        value = value.tolist()   # numpy arrays and scalars
    except Exception:   # (anything a caller sent: a message must still be made)
        pass
    text = _elided(value)
    try:
        length = len(value)
    except Exception:
        length = None
    if length is not None and not isinstance(value, (str, bytes)) and length > 6:
        text = f'{text} ({length} items)'
    if len(text) > MAX_SHOWN:
        text = f'{text[:MAX_SHOWN - 45]} ... {text[-30:]} ({len(text)} characters)'
    return text


def _elided(value, depth=0):
    """Return repr(value) with sequences longer than 6 items shortened around their middle."""
    if not isinstance(value, (list, tuple)):
        return _SHORT.repr(value)
    left, right = ('[', ']') if isinstance(value, list) else ('(', ')')
    if depth >= 3:
        return f'{left}...{right}' if value else f'{left}{right}'
    if len(value) > 6:
        head = ', '.join(_elided(item, depth + 1) for item in value[:3])
        tail = ', '.join(_elided(item, depth + 1) for item in value[-2:])
        return f'{left}{head}, ..., {tail}{right}'
    inner = ', '.join(_elided(item, depth + 1) for item in value)
    return f'{left}{inner}{"," if len(value) == 1 and right == ")" else ""}{right}'


def non_negative(name, value, unit, note=''):
    """Return ``value`` as a finite float >= 0, or raise PlanningError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise PlanningError(f'{name} must be a number of {unit}, got {value!r}')
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise PlanningError(f'{name} must be finite and >= 0 {unit}{note}, got {value!r}')
    return value
