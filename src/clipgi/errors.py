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


class InputTypeError(TypeError, ValueError):
    """An argument of the wrong type (e.g. ``scene.sun = "noon"``). Both a TypeError (the Python idiom) and a
    ValueError, so ``except ValueError`` catches every kind of bad input and the command line exits 2 on it."""


class UnknownObjectError(SceneError, KeyError):
    """An object id that is not in the scene (``scene.remove(99)``): a SceneError, and a KeyError as a
    mapping's missing key is."""

    __str__ = BaseException.__str__  # KeyError's own __str__ would quote the message
