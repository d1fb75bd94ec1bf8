"""The errors and warnings that wm-bo reports to its user, as opposed to its own bugs.

The ``wm-bo`` command turns a :class:`UserInputError` into exit status 2 and one line
``error: <message>``, and a :class:`RunStoppedError` into exit status 1 and one such line.
Every other exception is a bug: the command lets it show its traceback (exit status 1).
The messages name the field and what is allowed there.

Each class also derives from the builtin exception a library caller would expect
(``ValueError``, ``FileNotFoundError``, ``ImportError``), so ``except ValueError`` code
written against earlier versions still works.
"""

from __future__ import annotations


class UserInputError(ValueError):
    """Bad input: a config key, a CLI value, a design, a run folder, a missing file."""


class MissingFileError(UserInputError, FileNotFoundError):
    """A file or folder the user named does not exist or holds nothing usable."""


class MissingExtraError(UserInputError, ImportError):
    """An optional extra the input asks for (e.g. the ``dask`` evaluator) is not installed."""


class RunStoppedError(RuntimeError):
    """A run that its environment stopped (the Dask scheduler went away).

    Every evaluation that finished is already in ``history.csv``; ``--resume`` continues.
    """


class FaultWarning(UserWarning):
    """A fault that a run survived: a torn history line dropped, a worker lost and retried."""
