"""The controller: its arithmetic and its declarations.

Where to look:

- :mod:`.laws`: the law (Eq. 14 and super-twisting), the switching functions and the
  rules of the compensators;
- :mod:`.controller`: the controller sample, one compiled step (measurement and
  command in, u out, the states advanced) that the kernel, the stepping controller and
  the analysis call;
- :mod:`.arithmetic`: the controller's own arithmetic along a given trajectory (the
  law at many states, the sampled sliding recursion), which the feasibility report's
  predicted transients call instead of writing the law again;
- :mod:`.auxiliary`: the auxiliary system of Eq. 11 and its discretisation;
- :mod:`.sensor`: the sensor model of ``[sensor]`` (what the controller measures);
- :mod:`.sensing`: the controller-side resolution of the observer and its gains (the
  rule of ``"auto"``, each observer's defaults from its declaration);
- :mod:`.noise_layer`: the boundary layer a noisy sensor needs (a controller default);
- :mod:`.observers`: one module per observer (its keys and defaults, state size,
  compiled step, C text, what the analysis can say) and :mod:`.observers.registry`,
  which lists them and dispatches their steps (its docstring: how to add one).

This layer sits below :mod:`smcde.model`: the resolved
:class:`~smcde.model.problem.Problem` is built from the plant and the controller's
declarations (its gains, defaults, observer and boundary layer), so the model imports
the controller, never the other way round. Nothing here reads a Problem's type: what
turns a Problem into the controller's arrays (``smcde.model.controller_inputs``,
``smcde.model.observer_inputs``) lives beside the Problem. The compiled expression
programs the controller evaluates f-hat with are the scenario's
(:mod:`smcde.scenario.program`).
"""

__all__: list[str] = []
