"""bench.loadgen reads hey's CSV: percentiles of the 2xx answers only, statuses counted, and the
requests hey left out of the CSV (no answer) counted as errors, like answers neither 2xx nor
429."""

from __future__ import annotations

import pytest

from bench.loadgen import _parse

HEADER = ("response-time,DNS+dialup,DNS,Request-write,Response-delay,Response-read,status-code,"
          "offset")


def csv(rows: list[tuple[float, int, float]]) -> str:
    return "\n".join([HEADER] + [f"{t},0,0,0,{t},0,{s},{o}" for t, s, o in rows]) + "\n"


def test_accepted_latencies_exclude_shed_answers_and_missing_lines_are_errors() -> None:
    rows = [(0.010, 200, 0.0), (0.020, 200, 0.01), (0.001, 429, 0.02), (0.001, 429, 0.03),
            (0.005, 503, 0.04), (0.001, 422, 0.005)]
    run = _parse(csv(rows), connections=2, sent=8)
    assert run.statuses == {200: 2, 422: 1, 429: 2, 503: 1}
    assert run.shed == 2
    assert run.errors == 2 + 2  # two never answered, a 5xx and a 4xx other than 429
    assert run.percentile(50) == pytest.approx(0.015)
    assert run.seconds == pytest.approx(0.045)
    assert run.accepted_rate == pytest.approx(2 / 0.045)


def test_a_run_without_answers_has_no_latency() -> None:
    run = _parse(HEADER + "\n", connections=1, sent=5)
    assert run.errors == 5 and run.answered == 0 and run.rate == 0.0
    assert run.percentile(99) != run.percentile(99)  # nan


def test_an_open_loop_gives_each_connection_its_share_of_the_rate() -> None:
    from bench.loadgen import _command

    command = _command("http://h/x", 4, 100, "POST", "/b.json", rate=50.0)
    assert command[command.index("-q") + 1] == "12.5"
    assert "-q" not in _command("http://h/x", 4, 100, "GET", None)
