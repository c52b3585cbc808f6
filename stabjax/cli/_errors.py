"""Translate library errors into click usage errors (exit status 2, no traceback)."""

import functools

import click


def translate_errors(function):
    """Decorator for CLI commands: ``ValueError``, ``KeyError``, ``OSError``, a missing optional
    extra → ``click.UsageError`` (exit 2)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except click.ClickException:
            raise
        except ModuleNotFoundError as error:  # an optional extra that is not installed: the message says which
            raise click.UsageError(str(error)) from None
        except FileNotFoundError as error:
            raise click.UsageError(f"file not found: {error.filename or error}") from None
        except (ValueError, KeyError) as error:
            message = error.args[0] if error.args else str(error)
            raise click.UsageError(str(message)) from None
        except OSError as error:  # a full disk, a read-only or missing directory: the path and the cause
            where = error.filename or "output"
            raise click.UsageError(f"{where}: {error.strerror or error}") from None

    return wrapper


def show_warning_line(message, category, filename, lineno, file=None, line=None):
    """``warnings.showwarning`` for the command line: ``Warning: message``, one line, no source.

    The file and line of a library warning name stabjax internals, which mean nothing to the
    user of a command (the spec file and the option are in the message).
    """
    import sys

    stream = sys.stderr if file is None else file
    try:
        stream.write(f"Warning: {message}\n")
    except OSError:  # stderr closed: the warning is lost, the command goes on
        pass
