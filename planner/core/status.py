"""Status codes of a result (solvers, simulation): an integer, its words, success or not."""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    """Base of a result's status codes, each declared as ``NAME = code, message, success``.

    A member compares, hashes and serialises as its integer ``code``; ``message`` is the
    status in words and ``success`` whether the result counts as a success (its
    ``success`` property). Subclass it once per result type.
    """

    message: str
    success: bool

    def __new__(cls, code: int, message: str, success: bool) -> Status:
        member = int.__new__(cls, code)
        member._value_ = code
        member.message = message
        member.success = success
        return member
