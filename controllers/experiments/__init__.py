"""The experiments that run the controllers: scenarios, evaluation, scoring, sweeps and
tuning (the registry of controllers, config limits and documentation)."""

__all__: list[str] = []
