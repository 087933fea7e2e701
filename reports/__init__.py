"""HTML and Rerun reports and console tables."""

__all__: list[str] = []
