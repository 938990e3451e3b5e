import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402 - after the path is set


@pytest.fixture(scope="session")
def explore_built(tmp_path_factory):
    """The session's small simulated benchmark with its two trained models (tests/explore_store.py)."""
    from explore_store import shared_store

    return shared_store(tmp_path_factory)


@pytest.fixture
def explore_copy(explore_built, tmp_path):
    """A copy of it for one test (explorations add sessions); a copy is the same dataset (catalog id)."""
    return explore_built.copy(tmp_path)


@pytest.fixture(autouse=True)
def _console_width_from_the_environment(monkeypatch):
    """rich fixes a console's width when it is created with COLUMNS set (as in a CI shell); the tests set
    COLUMNS per test, so the CLI's consoles read it at each print, as they do in a fresh process."""
    from clothcli.cli import common

    for console in (common.console, common.err_console):
        monkeypatch.setattr(console, "_width", None)
