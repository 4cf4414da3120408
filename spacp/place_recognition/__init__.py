"""Place recognition: matchers that find the database frame a query shows."""

__all__ = []
