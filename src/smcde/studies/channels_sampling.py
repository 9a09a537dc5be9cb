"""What a study of a multi-input scenario may draw: its ``[plant.params]`` and
``[controller.params]``.

``parse_channels_vary("m2=uniform(1.0, 1.8)", scenario)`` reads a ``--vary`` (or a
``[tune.vary]`` entry) as :func:`smcde.parse_vary` does, with the bare name of one of the
scenario's parameters standing for ``plant.params.NAME`` (the true plant's; the
controller's model keeps its value), and refuses any other key in one line: the
per-channel gains, limits and x0 are given to :func:`smcde.simulate_batch` instead.
"""

from __future__ import annotations

from ..errors import ScenarioError
from ..runtime.arguments import text as text_arg
from ..scenario.channels import ChannelsScenario
from ..scenario.rules import suggest_then
from .joint import JointNormal
from .sampling import Distribution, parse_vary

__all__ = ["parse_channels_vary", "MODEL_PREFIXES"]

#: The keys a study of a multi-input scenario draws.
MODEL_PREFIXES = ("plant.params.", "controller.params.")


def parse_channels_vary(text: str, scenario: ChannelsScenario, *, source: str = "--vary"
                        ) -> Distribution | JointNormal:
    """Parse ``KEY=KIND(a, b)`` (or a joint normal) for a multi-input scenario.

    Parameters
    ----------
    text : str
        ``plant.params.NAME=...``, ``controller.params.NAME=...`` or ``NAME=...`` (a name
        of ``[plant.params]``: the plant's value).
    scenario : ChannelsScenario
    source : str
        Where the text came from, for messages.

    Raises
    ------
    ScenarioError
        Another key, or a name that is not a parameter of the scenario.

    Examples
    --------
    >>> from smcde.scenario.channels import channels_from_dict
    >>> sc = channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["g", "0"], ["0", "1"]],
    ...               "u_max": [2.0, 2.0], "params": {"g": 1.0}},
    ...     "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [1.0, 1.0]}})
    >>> str(parse_channels_vary("g=uniform(0.5, 1.5)", sc))
    'plant.params.g=uniform(0.5, 1.5)'
    """
    text_arg("text", text)
    params = sorted(scenario.params)
    names, sep, rest = text.partition("=")
    if sep:  # a bare parameter name stands for the plant's parameter
        keys = [part.strip() for part in names.split(",")]
        keys = [f"plant.params.{k}" if k in params else k for k in keys]
        text = ",".join(keys) + sep + rest
    for key in (n.strip() for n in text.partition("=")[0].split(",")):
        if not key.startswith(MODEL_PREFIXES):
            raise ScenarioError(
                f"{source} {text!r}: {key!r}: a study of a multi-input scenario draws "
                "plant.params.NAME and controller.params.NAME only (vary the per-channel "
                "gains, limits and x0 with smcde.simulate_batch)")
        name = key.split(".", 2)[2]
        if name not in params:
            raise ScenarioError(f"{source} {text!r}: {name!r} is not a parameter of the "
                                "scenario" + suggest_then(name, params, "parameters: "
                                                          + (", ".join(params) or "none")))
    return parse_vary(text, source=source)
