"""``check_bounds``: the one check of a config's number fields, raising the named ``ConfigError``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from edgegrasp.errors import ConfigError, EdgeGraspError, InputError
from edgegrasp.utils.config import check_bounds, config_from_dict


def test_config_error_is_an_input_error_and_a_value_error():
    assert issubclass(ConfigError, InputError)
    assert issubclass(ConfigError, EdgeGraspError) and issubclass(ConfigError, ValueError)


@pytest.mark.parametrize(
    ("value", "bounds", "message"),
    [
        (0, {"gt": 0}, "optim.lr must be > 0, got 0"),
        (-1.5, {"ge": 0}, "optim.lr must be ≥ 0, got -1.5"),
        (2, {"gt": 0, "le": 1}, r"optim.lr must be in \(0, 1\], got 2"),
        (-0.1, {"ge": 0, "le": 1}, r"optim.lr must be in \[0, 1\], got -0.1"),
        (1, {"lt": 1}, "optim.lr must be < 1, got 1"),
        (math.nan, {"gt": 0}, "optim.lr must be > 0, got nan"),
        ("fast", {"gt": 0}, "optim.lr must be a number > 0, got 'fast'"),
        (True, {"ge": 0}, "optim.lr must be a number ≥ 0, got True"),
        ((0.2, 0.0), {"gt": 0}, r"optim.lr must be > 0 \(each value\), got \(0.2, 0.0\)"),
    ],
)
def test_a_value_out_of_bounds_names_the_field_and_the_value(value, bounds, message):
    with pytest.raises(ConfigError, match=message):
        check_bounds("optim.lr", value, **bounds)


@pytest.mark.parametrize(
    ("value", "bounds"),
    [(1e-9, {"gt": 0}), (0, {"ge": 0}), (1, {"gt": 0, "le": 1}), (np.int64(3), {"ge": 1}),
     (np.float32(0.5), {"gt": 0, "lt": 1}), ((1, 2, 3), {"ge": 1}), ((), {"gt": 0}), (math.inf, {"gt": 0})],
)
def test_values_within_bounds_pass(value, bounds):
    check_bounds("x", value, **bounds)


def test_no_bound_is_a_programming_error():
    with pytest.raises(TypeError, match="at least one"):
        check_bounds("x", 1)


@dataclass(frozen=True)
class _Tiny:
    steps: int = 1

    def __post_init__(self) -> None:
        check_bounds("tiny.steps", self.steps, ge=1)


def test_the_config_loader_keeps_the_named_error_and_says_where():
    with pytest.raises(ConfigError, match=r"config inner: tiny.steps must be ≥ 1, got 0"):
        config_from_dict(_Tiny, {"steps": 0}, "inner")
