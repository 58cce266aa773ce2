"""One-line messages for values that used to crash the cross-field checks."""

from __future__ import annotations

import pytest

from reformation.config.scenario import load_scenario
from reformation.config.validation import InputError


@pytest.mark.parametrize("override, message", [
    # found by tests/test_fuzz.py: the ratio to dt overflowed to inf, and round(inf) raised OverflowError
    ({"sensing.sampling_period": 8.98846567431158e+306},
     "sensing.sampling_period must be a positive multiple of simulation.dt (0.05); got 8.98846567431158e+306"),
    ({"simulation.duration": 8.98846567431158e+306},
     "simulation.duration must be a finite number of steps simulation.dt (0.05); got 8.98846567431158e+306"),
])
def test_huge_times_are_refused_with_one_line(override, message):
    with pytest.raises(InputError) as err:
        load_scenario("paper-linear", override)
    assert str(err.value) == message
