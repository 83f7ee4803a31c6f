class DataError(ValueError):
    """Bad input data. The message names the file, the record and what is wrong."""

    def __init__(self, where: str, record: str | None, problem: str):
        self.where, self.record, self.problem = where, record, problem
        at = f"{where}: {record}: " if record else f"{where}: "
        super().__init__(at + problem)

    def __str__(self) -> str:
        return self.args[0]


class NotFound(DataError, KeyError):
    """A lookup of something the data does not hold (a viewpoint, a feature key); still a ``KeyError`` for code
    that catches one, but it prints as a sentence, not a key's repr."""
