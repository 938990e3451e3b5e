import signal
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402 - after the path is set

# A suite started as a background job (`cmd &` in a script, no job control) inherits SIGINT ignored, and so would
# every clothcli process the tests start: their Ctrl-C tests would then hang or see the command run on. The tests
# stand where a person presses Ctrl-C, so they run with Python's own handler (a child starts with the default).
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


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
