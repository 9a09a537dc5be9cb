"""The observers of the controller sample: x_hat from the measured channels.

One module per observer (:mod:`.finite_difference`, :mod:`.levant`, :mod:`.high_gain`,
:mod:`.extended_kalman`), each holding everything that is that observer's; the model
they predict with in :mod:`.model`; :mod:`.registry` lists them and dispatches their
compiled steps (its docstring says how to add one).
"""

__all__: list[str] = []
