"""bench/targets.py: verdict lines and the exit status a bench returns."""

from __future__ import annotations

import math

import pytest

from bench.targets import Target, Targets, quantity


def test_a_missed_target_says_not_met_and_fails_the_run() -> None:
    targets = Targets()
    targets.check("HTTP plan p50 overhead", 2.31, "<=", 3, "ms")
    missed = targets.check("control periods missed at 50 robots", 5.1, "<", 1, "%")
    assert targets.lines() == [
        "met      HTTP plan p50 overhead: 2.31 ms (target <= 3 ms)",
        "NOT MET  control periods missed at 50 robots: 5.1% (target < 1%)",
    ]
    assert targets.missed == [missed]
    assert targets.exit_code() == 1


def test_all_met_exits_zero_and_an_unmeasured_target_is_skipped_not_failed() -> None:
    targets = Targets()
    targets.check("speed-up vs peer", 73.4, ">=", 50, "x")
    skipped = targets.check("peer", None, ">=", 50, "x")
    nan = targets.check("latency", math.nan, "<=", 2, "ms")
    assert skipped.verdict == nan.verdict == "skipped"
    assert skipped.line() == "skipped  peer: not measured (target >= 50x)"
    assert targets.exit_code() == 0


def test_report_prints_the_lines_under_the_title_and_returns_the_exit_status(
        capsys: pytest.CaptureFixture[str]) -> None:
    targets = Targets()
    targets.check("HTTP plan p50 overhead", 4.0, "<=", 3, "ms")
    assert targets.report("Targets:") == 1
    assert capsys.readouterr().out == (
        "Targets:\n  NOT MET  HTTP plan p50 overhead: 4 ms (target <= 3 ms)\n")


@pytest.mark.parametrize(("value", "op", "limit", "met"), [
    (3.0, "<=", 3.0, True), (3.0, "<", 3.0, False), (3.0, ">=", 3.0, True),
    (3.0, ">", 3.0, False), (3.33, "<=", 3.0, False)])
def test_comparisons_at_the_boundary(value: float, op: str, limit: float, met: bool) -> None:
    assert Target("t", value, op, limit).met is met


def test_unknown_comparison_is_refused() -> None:
    with pytest.raises(ValueError, match="op must be one of"):
        Target("t", 1.0, "==", 1.0)


def test_quantities_keep_three_digits_without_exponents() -> None:
    assert quantity(0.00512, "%") == "0.00512%"
    assert quantity(1234.4, "ms") == "1234 ms"
    assert quantity(512, "") == "512"


def test_the_bench_command_hands_options_to_the_one_benchmark_named(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import bench.__main__ as command
    import bench.fleet_traffic
    import bench.tracking

    seen: list[list[str]] = []
    monkeypatch.setattr(bench.fleet_traffic, "main", lambda argv=(): seen.append(list(argv)) or 0)
    monkeypatch.setattr(bench.tracking, "main", lambda: 1)
    assert command.main(["fleet-traffic", "--quick", "--only", "aisle"]) == 0
    assert seen == [["--quick", "--only", "aisle"]]
    assert command.main(["fleet-traffic", "tracking", "--quick"]) == 2
    assert command.main(["tracking", "--quick"]) == 2
    assert command.main(["tracking"]) == 1
    assert "NOT MET: targets missed in tracking" in capsys.readouterr().out
