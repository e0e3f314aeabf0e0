"""The stock model's one error type: a stock, tool or option that cannot work (a user's mistake,
shown as a readable message, never a traceback)."""


class StockError(ValueError):
    pass
