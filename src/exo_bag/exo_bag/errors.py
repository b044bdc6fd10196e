"""The errors of exo_bag, in one module that imports nothing of exo_bag.

They are re-exported where they were first defined (:mod:`.writer` for the bag errors,
:mod:`.cdr` for :class:`CdrError`), so ``from exo_bag.writer import BagFormatError`` still works.
"""

from __future__ import annotations

from exo_dynamics.errors import ExoError

__all__ = ["BagClosedError", "BagError", "BagFormatError", "CdrError",
           "MessageDefinitionNotFoundError"]


class BagError(ExoError):
    """A bag cannot be written, read or recovered."""


class BagFormatError(BagError, ValueError):
    """A file is not a (readable) MCAP bag or a metadata.yaml is malformed."""


class BagClosedError(BagError, RuntimeError):
    """A write was attempted on a closed BagWriter."""


class MessageDefinitionNotFoundError(BagError, LookupError):
    """No installed ``share/<pkg>/msg/<Type>.msg`` was found for a message type."""


class CdrError(ExoError, ValueError):
    """A byte string is not a valid CDR serialisation of the expected message type."""
