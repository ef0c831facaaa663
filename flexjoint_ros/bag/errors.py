"""The one exception type of the bag package."""


class BagError(ValueError):
    """
    A bag that cannot be written, opened or read as asked.

    The message is one line that names the bag (or topic) and the problem, and, where
    there is one, the way out (for a bag whose recorder died: ``flexjoint bag recover``).
    """
