"""rover_control.model.settings: one declaration per parameter."""

from dataclasses import dataclass, FrozenInstanceError
from types import SimpleNamespace

import pytest

from rover_control.model.settings import check, from_values, Param, params_of, setting


@dataclass(frozen=True)
class Gains:
    kp: float = setting(0.2, 'proportional gain', 'N m s/rad', 0.0, 1.0)
    steps: int = setting(3, 'iterations', '', 1, 10)
    mode: str = setting('lq', 'controller', choices=('speed_pi', 'lq'))
    on: bool = setting(True, 'a switch')
    not_a_parameter: float = 1.0


def test_the_declaration_gives_the_params_in_field_order():
    params = params_of(Gains)
    assert [p.name for p in params] == ['kp', 'steps', 'mode', 'on']
    assert params[0] == Param('kp', 0.2, 'proportional gain', 'N m s/rad', 0.0, 1.0)
    assert params[2].choices == ('speed_pi', 'lq')
    narrowed = params_of(Gains, ranges={'kp': (0.0, 0.5)})
    assert (narrowed[0].lo, narrowed[0].hi) == (0.0, 0.5)
    assert Gains().kp == 0.2 and Gains().not_a_parameter == 1.0
    with pytest.raises(FrozenInstanceError):
        Gains().kp = 0.3


@pytest.mark.parametrize('change, reason', [
    (dict(kp=2.0), 'kp = 2.0 outside [0, 1]'),
    (dict(kp=float('nan')), 'kp = nan is not finite'),
    (dict(kp='0.2'), 'is not a number'),
    (dict(kp=True), 'is not a number'),
    (dict(steps=2.5), 'steps = 2.5 is not an integer'),
    (dict(steps=0), 'outside [1, 10]'),
    (dict(mode='pid'), "mode = 'pid' not one of ['speed_pi', 'lq']"),
    (dict(on=1), 'is not a bool'),
])
def test_check_names_the_first_bad_field(change, reason):
    with pytest.raises(KeyError) as err:
        check(Gains(**change), KeyError)
    assert reason in str(err.value)


def test_good_values_pass_and_an_integer_is_a_number():
    g = Gains(kp=1, steps=10, mode='speed_pi', on=False)
    assert check(g) is g


def test_from_values_reads_a_parameter_snapshot():
    snapshot = SimpleNamespace(kp=0.5, steps=2, mode='lq', on=True, other=7)
    assert from_values(Gains, snapshot) == Gains(kp=0.5, steps=2)
    assert from_values(Gains, snapshot, not_a_parameter=3.0).not_a_parameter == 3.0
