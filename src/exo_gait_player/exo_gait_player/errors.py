"""Exceptions of the gait pipeline.

They extend :mod:`exo_dynamics.errors`, so a caller can catch ``ConfigFileError`` /
``ParameterError`` for every package of the stack. Messages read
``<file>: <field>: expected <X>, got <Y>``.
"""

from __future__ import annotations

from pathlib import Path

from exo_dynamics.errors import ConfigFileError, ParameterError

__all__ = ["ConfigFileError", "ParameterError", "GaitDataError", "TooFewCyclesError", "file_error",
           "read_text"]

#: Longest "got ..." part of a message, characters (a whole header row would make a novel).
MAX_GOT_CHARS = 2000


class GaitDataError(ConfigFileError):
    """A gait recording (or a saved reference) cannot be used: the message names file and field."""


class TooFewCyclesError(GaitDataError):
    """Fewer complete accepted cycles between right heel strikes than required (``min_cycles``).

    A caller can catch this one to fall back to reading the file as a single cycle."""


def file_error(path, field: str, expected: str, got: str, cls: type = GaitDataError) -> GaitDataError:
    """Build a :class:`GaitDataError` with the project's message format.

    Parameters
    ----------
    path : str or os.PathLike or None
        The file concerned (``"<memory>"`` when the data did not come from a file).
    field : str
        The column, parameter or header field that is wrong.
    expected, got : str
        What was expected and what was found (newlines become spaces; ``got`` is cut at
        :data:`MAX_GOT_CHARS`): the message is always one line.
    cls : type
        :class:`GaitDataError` or a subclass.
    """
    return _error(cls, path, field, expected, got)


def _one_line(text: str, limit: int | None = None) -> str:
    text = " ".join(str(text).splitlines())
    if limit is not None and len(text) > limit:
        text = text[:limit - 5] + " ..."
    return text


def _error(cls, path, field: str, expected: str, got: str) -> GaitDataError:
    where = "<memory>" if path is None else str(path)
    return cls(_one_line(f"{where}: {field}: expected {expected}, got {_one_line(got, MAX_GOT_CHARS)}"))


def read_text(path, expected: str) -> str:
    """The text of a UTF-8 file, or a one-line :class:`GaitDataError` saying why it is not one.

    A leading byte-order mark is dropped. Empty files, files with NUL bytes (binary data) and
    bytes that are not UTF-8 are rejected, naming the file, the offset and ``expected``.

    Parameters
    ----------
    path : str or Path
    expected : str
        The expected form, for the message (``"a UTF-8 CSV with a header row ..."``).

    Returns
    -------
    str

    Raises
    ------
    GaitDataError
        ``<file>: file: expected <expected>, got <what the bytes are>``.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise file_error(path, "file", expected, f"{type(exc).__name__}: {exc.strerror or exc}") from None
    if not data:
        raise file_error(path, "file", expected, "an empty file (0 bytes)")
    nul = data.find(b"\0")
    if nul >= 0:
        raise file_error(path, "file", expected, f"binary data (a NUL byte at offset {nul} of {len(data)})")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise file_error(path, "file", expected,
                         f"bytes that are not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start} "
                         f"of {len(data)}: a binary file?)") from None
