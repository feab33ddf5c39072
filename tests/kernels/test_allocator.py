"""qsim.kernels.allocator: glibc heap settings applied by the qsim command (not by `import qsim`),
and the ways to leave them alone.

Whether they are in effect is checked in fresh interpreters (the settings are per process).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

from qsim.kernels import allocator


def test_wanted_only_on_linux_without_the_users_own_settings():
    assert allocator.wanted({}, "linux")
    assert not allocator.wanted({}, "darwin") and not allocator.wanted({}, "win32")
    assert not allocator.wanted({"QSIM_MALLOC": "system"}, "linux")
    assert not allocator.wanted({"QSIM_MALLOC": " System "}, "linux")
    for var in allocator.USER_VARIABLES:
        assert not allocator.wanted({var: "1048576"}, "linux")  # the user's glibc settings win
    assert allocator.wanted({"QSIM_MALLOC": "", "MALLOC_ARENA_MAX": "2"}, "linux")  # unrelated variables


def applied_in_fresh_process(code: str, **env) -> bool:
    """``allocator.applied`` after running ``code`` in a fresh interpreter with ``env``."""
    base = {k: v for k, v in os.environ.items() if k not in allocator.USER_VARIABLES and k != "QSIM_MALLOC"}
    probe = f"{code}\nimport qsim.kernels.allocator as a; print(a.applied)"
    out = subprocess.run([sys.executable, "-c", probe], env={**base, **env}, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip().splitlines()[-1] == "True"


GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"

# the console script's main() with a quick command (`qsim --version` exits through SystemExit)
RUN_CLI = """import sys
from qsim.cli.app import main
sys.argv = ["qsim", "--version"]
try:
    main()
except SystemExit:
    pass"""


@pytest.mark.parametrize("env", [{}, {"QSIM_MALLOC": "system"}, {"MALLOC_TOP_PAD_": "65536"}])
def test_import_leaves_the_settings_alone(env):
    assert applied_in_fresh_process("import qsim", **env) is False
    assert applied_in_fresh_process("import qsim.cli.app", **env) is False  # loading the CLI is not running it


@pytest.mark.parametrize("env, expected", [({}, GLIBC), ({"QSIM_MALLOC": "system"}, False),
                                           ({"MALLOC_TOP_PAD_": "65536"}, False)])
def test_the_cli_applies_the_settings_unless_told_not_to(env, expected):
    assert applied_in_fresh_process(RUN_CLI, **env) is expected
