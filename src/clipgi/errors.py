"""Exceptions that clipgi raises for bad input."""


class SceneError(ValueError):
    """A scene file or scene description is invalid.

    The message names the file (when there is one) and what is wrong with it, e.g.
    ``SceneError("room.obj: face 12 refers to vertex 40, but there are 38 vertices")``.
    It subclasses :class:`ValueError`, so ``except ValueError`` catches it too.
    """

    def __init__(self, message: str, path: str | None = None):
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)
