"""rover_bench climb's bound: computed over the samples the quasi-static one-contact-per-wheel
model describes, and never above the bound over every sample."""

import math

import numpy as np
import pytest

from rover_control.bench import climb
from rover_control.geometry import load_rover

NAN = float('nan')


def test_modelled_needs_every_wheel_down_at_one_place_and_no_body_on_the_ground():
    assert climb.modelled([1.0, 1.0, 1.0, 1.0, 0.9999, 1.0], 0)
    assert not climb.modelled([1.0, 1.0, NAN, 1.0, 1.0, 1.0], 0)      # NaN: in the air
    assert not climb.modelled([1.0, 0.71, 1.0, 1.0, 1.0, 1.0], 0)     # floor and wall
    assert not climb.modelled([1.0] * 6, 1)                           # a link touches


def _sample(slope_deg: float, single: bool) -> dict:
    model = load_rover()
    half = math.radians(slope_deg) / 2
    return {'q': {j: 0.0 for j in model.movable_joints},
            'angles': [math.radians(slope_deg)] * 6, 'in_contact': [True] * 6,
            # REP 103: nose up on an upslope is a negative pitch about y
            'orientation': [0.0, -math.sin(half), 0.0, math.cos(half)],
            'modelled': single}


def test_the_bound_leaves_out_two_contact_samples():
    path = [_sample(0.0, True), _sample(20.0, True), _sample(30.0, False)]
    bound, bound_all, used, aside = climb._bound(path)
    assert (used, aside) == (2, 1)
    # the quasi-static limit of a planar slope is tan(slope) (every wheel on it)
    assert bound == pytest.approx(math.tan(math.radians(20.0)), rel=0.02)
    assert bound_all == pytest.approx(math.tan(math.radians(30.0)), rel=0.02)
    assert bound <= bound_all
    assert np.isfinite(bound)
