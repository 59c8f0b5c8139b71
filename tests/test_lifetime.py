"""The shared pieces that several rooms use: ``with`` closing, settings from options, JSON of dataclasses."""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass

import numpy as np
import pytest

from foosworld.jsonio import fields_dict
from foosworld.lifetime import Closing
from foosworld.sim.options import SimChoice, settings_from_args


class _Thing(Closing):
    def __init__(self, fail: bool) -> None:
        self.fail, self.closed = fail, False

    def close(self) -> None:
        self.closed = True
        if self.fail:
            raise OSError("driver gone")


def test_with_closes_on_a_normal_exit_and_a_failed_close_is_raised() -> None:
    with _Thing(fail=False) as t:
        pass
    assert t.closed
    with pytest.raises(OSError, match="driver gone"), _Thing(fail=True):
        pass


def test_the_first_error_propagates_and_the_failed_close_is_logged(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.ERROR), pytest.raises(ValueError, match="the real error"), _Thing(fail=True):
        raise ValueError("the real error")
    assert "could not close the _Thing while handling ValueError" in caplog.text


@dataclass(frozen=True)
class _Settings(SimChoice):
    shots: int = 8
    video: bool = True


def test_settings_from_args_takes_the_options_of_the_same_names_then_the_overrides() -> None:
    args = argparse.Namespace(table="a", pose=3, seed=7, shots=2, json=True, no_video=True)
    cfg = settings_from_args(_Settings, args, video=not args.no_video)
    assert cfg == _Settings(table="a", pose=3, seed=7, shots=2, video=False)


@dataclass(frozen=True)
class _Inner:
    k: tuple[float, float]


@dataclass(frozen=True)
class _Outer:
    name: str
    inner: tuple[_Inner, ...]
    value: float


def test_fields_dict_expands_nested_dataclasses_and_makes_values_plain() -> None:
    d = fields_dict(_Outer("x", (_Inner((1.0, np.float64(2.0))),), float("nan")), rename={"value": "v"})
    assert d == {"name": "x", "inner": [{"k": [1.0, 2.0]}], "v": None}
    assert type(d["inner"][0]["k"][1]) is float
