"""Shared by the tests of input errors: the message of an :class:`InputError`, checked to be one line."""

import pytest

from reformation.config.validation import InputError


def one_line_error(fn, *args, **kwargs) -> str:
    """The message of the :class:`InputError` that ``fn(*args, **kwargs)`` raises; it must be one line."""
    with pytest.raises(InputError) as err:
        fn(*args, **kwargs)
    msg = str(err.value)
    assert "\n" not in msg, msg
    return msg
