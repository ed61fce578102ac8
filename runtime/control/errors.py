"""The control layer's own error: a design or run setting that cannot work.

Controllers know nothing of scenario files; the message starts with the setting's dotted name
(``input.fast: the fast loop is not Hurwitz ...``) so that the application layer can report it as a
field of the file the setting came from.
"""

__all__ = ["DesignError"]


class DesignError(ValueError):
    """A controller cannot be designed or run as asked (an unstable design, a step too long for it)."""
