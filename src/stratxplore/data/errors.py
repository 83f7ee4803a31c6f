class DataError(ValueError):
    """Bad input data. The message names the file, the record and what is wrong."""

    def __init__(self, where: str, record: str | None, problem: str):
        self.where, self.record, self.problem = where, record, problem
        at = f"{where}: {record}: " if record else f"{where}: "
        super().__init__(at + problem)
