"""Shared pytest configuration."""

import subprocess

from rolling_drake.compiled import fast_path_available, fast_path_reason, find_c_compiler


def pytest_report_header(config):
    """Which path the tests use (CI logs show it): the compiled C (the compiler and its version)
    or the Python fallback and why."""
    if not fast_path_available():
        return f"rolling_drake Python fallback: {fast_path_reason()}"
    compiler = find_c_compiler()
    try:
        version = subprocess.run(
            [compiler, "--version"], capture_output=True, text=True, timeout=10
        ).stdout.splitlines()[0]
    except (OSError, IndexError, subprocess.TimeoutExpired):
        version = "version unknown"
    return f"rolling_drake compiled path: {compiler} ({version})"
