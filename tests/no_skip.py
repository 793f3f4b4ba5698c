"""A pytest plugin: with ILC_PIN_NO_SKIP=1 in the environment every skipped test (and every
module skipped at collection, e.g. by `pytest.importorskip`) is reported as a failure that
quotes the skip's reason, so a run proves that nothing was left out. CI sets it (`.ci/run`);
a local run without it may skip what docs/guide/testing.md lists. Expected failures
(`xfail`) are not skips and stay as they are."""

from __future__ import annotations

import os
from typing import Any

import pytest

SWITCH = "ILC_PIN_NO_SKIP"


def _on() -> bool:
    return os.environ.get(SWITCH, "") not in ("", "0")


def _failed(report: Any) -> None:
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    reason = reason.removeprefix("Skipped: ")
    report.outcome = "failed"
    report.longrepr = f"skipped, and {SWITCH}=1 makes every skip a failure: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Any:
    outcome = yield
    report = outcome.get_result()
    if _on() and report.skipped and not hasattr(report, "wasxfail"):
        _failed(report)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Any:
    outcome = yield
    report = outcome.get_result()
    if _on() and report.skipped:
        _failed(report)
