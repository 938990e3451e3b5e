"""Run several clothcli commands in this one process and print their exit codes and output as JSON.

Used by test_read_only_store.py inside a private read-only mount (one mount namespace for all commands).
argv[1]: {"root": DATA, "commands": [[...], ...], "results": FILE} (FILE outside the read-only store).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys

os.environ["COLUMNS"] = "200"
os.environ.pop("CLOTHCLI_DATA", None)
spec = json.loads(sys.argv[1])
os.environ["XDG_CACHE_HOME"] = spec["cache_home"]  # a read-only store's decoded cache goes here

from clothcli.cli.app import run  # noqa: E402 - after the environment is set

results = []
for argv in spec["commands"]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = run(["--data", spec["root"], *argv])
        except BaseException as exc:  # noqa: BLE001 - a traceback is a finding, reported as such
            code, err = -1, io.StringIO(f"{type(exc).__name__}: {exc}")
    results.append({"code": code, "out": out.getvalue(), "err": err.getvalue()})
with open(spec["results"], "w") as fh:
    json.dump(results, fh)
