"""Translate library errors into click usage errors (exit status 2, no traceback)."""

import functools

import click


def translate_errors(function):
    """Decorator for CLI commands: ``ValueError``, ``KeyError``, ``FileNotFoundError`` → ``click.UsageError``."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except click.ClickException:
            raise
        except FileNotFoundError as error:
            raise click.UsageError(f"file not found: {error.filename or error}") from None
        except (ValueError, KeyError) as error:
            message = error.args[0] if error.args else str(error)
            raise click.UsageError(str(message)) from None

    return wrapper
