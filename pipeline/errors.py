"""Error types and the exit codes they map to (DESIGN §6).

Library code raises these; only `pipeline.cli` turns them into an exit code and one line on
stderr. Each message says what was wrong, where, and what to do.

| code | meaning                                                        |
|------|----------------------------------------------------------------|
| 0    | ok                                                             |
| 1    | internal error (a bug: the traceback is printed)                |
| 2    | usage error (bad flags or config values)                        |
| 3    | bad input (corrupt, truncated, oversize file; unsafe path)      |
| 4    | validation failed (`walkcap check` or a stage's output check)   |
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3
EXIT_VALIDATION = 4


class WalkcapError(Exception):
    """Base of every error a user can cause; `exit_code` is what the CLI returns."""

    exit_code = EXIT_INTERNAL


class UsageError(WalkcapError):
    """A flag, config key or value that does not make sense."""

    exit_code = EXIT_USAGE


class ConfigError(UsageError):
    """A config file or `--set` override that names an unknown key or a bad value."""


class BadInputError(WalkcapError):
    """An input file that is missing, corrupt, truncated, oversize or unsafe."""

    exit_code = EXIT_BAD_INPUT


class UnsafePathError(BadInputError):
    """An asset path that leaves the run directory or is not a plain relative path."""


class ValidationFailed(WalkcapError):
    """A stage that breaks the USD contract; `findings` holds every failed rule."""

    exit_code = EXIT_VALIDATION

    def __init__(self, message: str, findings: list | None = None):
        super().__init__(message)
        self.findings = list(findings or [])
