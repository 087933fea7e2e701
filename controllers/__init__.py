"""MIT-Cheetah-style controllers, robot descriptions and the MuJoCo harness."""

__all__: list[str] = []
