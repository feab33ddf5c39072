"""qsim.kernels.allocator: glibc heap settings applied on import, and the ways to leave them alone.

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


def applied_in_fresh_process(**env) -> bool:
    base = {k: v for k, v in os.environ.items() if k not in allocator.USER_VARIABLES and k != "QSIM_MALLOC"}
    out = subprocess.run([sys.executable, "-c", "import qsim.kernels.allocator as a; print(a.applied)"],
                         env={**base, **env}, capture_output=True, text=True, check=True)
    return out.stdout.strip() == "True"


GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"


@pytest.mark.parametrize("env, expected", [({}, GLIBC), ({"QSIM_MALLOC": "system"}, False),
                                           ({"MALLOC_TOP_PAD_": "65536"}, False)])
def test_import_applies_the_settings_unless_told_not_to(env, expected):
    assert applied_in_fresh_process(**env) is expected
