"""The two exceptions the core raises on purpose (everything else is a bug).

* :class:`SceneError` — bad input: the message names the object or setting that is wrong.
* :class:`Cancelled` — a ``cancel()`` callback asked the job to stop; nothing is returned.
"""


class SceneError(ValueError):
    """Bad input: the message names the object or setting that is wrong."""


class Cancelled(Exception):
    """Raised when a ``cancel()`` callback asked to stop."""
