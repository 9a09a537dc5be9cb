"""The observers of the controller sample: x_hat from the measured channels.

:mod:`.steps` holds the compiled step of every observer (finite differences, Levant's
differentiator, the high-gain and extended state observers, the Kalman filters).
"""

__all__: list[str] = []
