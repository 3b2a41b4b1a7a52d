"""Temporary edits of the open file, each recorded so that ``restore`` puts back exactly what was there.

``c3rc compare`` swaps materials, the world and render settings on the in-memory file only; it never
saves, and after ``restore`` the scene is as it was opened (temporary datablocks removed).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


class SceneEdits:
    """Undo log: a stack of callables run in reverse order by ``restore``."""

    def __init__(self) -> None:
        self._undo: list[Callable[[], None]] = []

    def set(self, owner: object, attr: str, value: object) -> None:
        """``setattr(owner, attr, value)``, remembering the old value."""
        old = getattr(owner, attr)
        self._undo.append(lambda: setattr(owner, attr, old))
        setattr(owner, attr, value)

    def temp(self, collection: object, block: object) -> object:
        """A datablock created for the comparison: removed again on restore."""
        name = block.name

        def remove() -> None:
            if name in collection:
                collection.remove(collection[name])

        self._undo.append(remove)
        return block

    def on_restore(self, undo: Callable[[], None]) -> None:
        self._undo.append(undo)

    def restore(self) -> None:
        while self._undo:
            self._undo.pop()()


@contextmanager
def edits() -> Iterator[SceneEdits]:
    log = SceneEdits()
    try:
        yield log
    finally:
        log.restore()
