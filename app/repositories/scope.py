"""Tenancy scope: which studio's rows a query may see."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import Select


@dataclass(frozen=True)
class Scope:
    """The caller's studio; ``all_studios`` for admins (and for workers acting on a job)."""

    studio_id: str
    all_studios: bool = False

    def apply(self, stmt: Select[Any], column: Any) -> Select[Any]:
        return stmt if self.all_studios else stmt.where(column == self.studio_id)


SYSTEM = Scope(studio_id="", all_studios=True)
