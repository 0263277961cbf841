"""Shared assertions of the CLI tests."""

from __future__ import annotations

from click.testing import Result


def assert_clean_error(result: Result, *words: str, exit_codes: tuple[int, ...] = (2,)) -> None:
    """The command failed with a message holding ``words``, and no exception escaped.

    ``CliRunner`` catches an escaping exception and prints nothing, so "no traceback in the
    output" proves nothing: what matters is that click ended the command (``SystemExit``) rather
    than an exception of the library or of Python.
    """
    escaped = result.exception is not None and not isinstance(result.exception, SystemExit)
    assert not escaped, f"{type(result.exception).__name__}: {result.exception}"
    assert result.exit_code in exit_codes, (result.exit_code, result.output)
    for word in words:
        assert word in result.output, (word, result.output)
    assert "Traceback" not in result.output
