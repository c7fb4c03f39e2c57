"""Shared checks for parameter objects: every error names the field, the value and what is allowed."""
import math


def require(cond: bool, owner: str, field: str, value, allowed: str) -> None:
    if not cond:
        raise ValueError(f"{owner}.{field} = {value!r} is not allowed: {allowed}")


def positive(owner: str, field: str, value) -> None:
    require(isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
            owner, field, value, "must be a finite number > 0")


def non_negative(owner: str, field: str, value) -> None:
    require(isinstance(value, (int, float)) and math.isfinite(value) and value >= 0,
            owner, field, value, "must be a finite number >= 0")
