"""``--shard I/N``: split one batch into N farm tasks with no coordination. Pure (no bpy).

Shard I of N takes every N-th input starting at the I-th (1-based), in the order the inputs were given
(FILE arguments first, then ``--inputs-from``). The same list gives every task the same split, so N tasks
started anywhere process each input exactly once; the farm job templates in ``farm/`` rely on this rule.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TypeVar

from .errors import UsageError

T = TypeVar("T")
_FORM = re.compile(r"\s*(\d+)\s*/\s*(\d+)\s*")


@dataclass(frozen=True)
class Shard:
    index: int  # 1-based
    count: int

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def select(self, items: list[T]) -> list[T]:
        """The items of this shard: positions index-1, index-1+count, ... (0-based)."""
        return items[self.index - 1::self.count]


def parse_shard(text: str) -> Shard:
    """``"2/4"`` -> Shard(2, 4); anything else is a UsageError naming ``--shard``."""
    match = _FORM.fullmatch(text)
    if not match:
        raise UsageError(f"{text!r} is not I/N (e.g. 2/4: the second of four shards)", where="--shard")
    index, count = int(match.group(1)), int(match.group(2))
    if count < 1 or not 1 <= index <= count:
        raise UsageError(f"{text!r}: I must be between 1 and N, and N at least 1", where="--shard")
    return Shard(index, count)
