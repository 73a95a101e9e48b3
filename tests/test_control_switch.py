"""The control plane sets the GIL switch interval while its loop runs and puts the previous one
back when it closes (ControlOptions.switch_interval); a plane that does not drive its loop, or
with the option ``None``, leaves it alone."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest

from link.config import ZenohSettings, free_tcp_port
from service.control import ControlOptions, ControlPlane


def settings() -> ZenohSettings:
    return ZenohSettings(listen=(f"tcp/127.0.0.1:{free_tcp_port()}",))


@pytest.fixture
def interval() -> Iterator[float]:
    """A switch interval unlike every option below, put back after the test."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(0.004)
    yield sys.getswitchinterval()
    sys.setswitchinterval(before)


def test_the_driving_plane_sets_the_interval_and_puts_it_back(interval: float) -> None:
    with ControlPlane(settings(), options=ControlOptions(freeze_heap=False,
                                                         switch_interval=0.0005)):
        assert sys.getswitchinterval() == pytest.approx(0.0005)
    assert sys.getswitchinterval() == interval


@pytest.mark.parametrize("options, drive", [(ControlOptions(freeze_heap=False), False),
                                            (ControlOptions(freeze_heap=False,
                                                            switch_interval=None), True)])
def test_no_loop_or_no_option_leaves_the_interval(interval: float, options: ControlOptions,
                                                  drive: bool) -> None:
    with ControlPlane(settings(), options=options, drive_loop=drive):
        assert sys.getswitchinterval() == interval
    assert sys.getswitchinterval() == interval


@pytest.mark.parametrize("bad", [0.0, -1.0, 0.5])
def test_an_interval_out_of_range_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="switch_interval"):
        ControlOptions(switch_interval=bad)
