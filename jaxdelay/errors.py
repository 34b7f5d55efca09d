"""Errors that reach users: each names the file and the field, and says how to fix it."""
from __future__ import annotations


class InputError(ValueError):
    """Bad user input (file, field, flag). The CLI prints it as one line and exits with code 2.

    Parameters
    ----------
    message : what is wrong and how to fix it.
    source : the file (or flag) the bad value came from, if any.
    field : the field inside that file, if any.
    """

    def __init__(self, message: str, source: str | None = None, field: str | None = None):
        self.message = message
        self.source = source
        self.field = field
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = ""
        if self.source and self.field:
            where = f"{self.source}: field '{self.field}': "
        elif self.source:
            where = f"{self.source}: "
        elif self.field:
            where = f"field '{self.field}': "
        return where + self.message


class SolverFailure(RuntimeError):
    """Every solver tried failed on an SDP; the message lists each attempt's status."""
