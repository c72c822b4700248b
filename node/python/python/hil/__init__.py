"""A program of the user's in a hil loop: a controller, a reference generator or a plant.

``hil up`` starts the program in the controller's place (``[controller] kind = "process"``);
the program opens the loop and answers every tick::

    import hil

    with hil.Controller() as ctrl:
        q = ctrl.info.sensor_index("position_m")
        for tick in ctrl.ticks():
            ctrl.send(tick.k, [0.5 * -tick.sensor[q]])

The contract is the loop's own: in lockstep every tick waits for its command, in real time a
late command is a miss the plant counts; a dead peer ends ``ticks()`` with a ``LoopError``
naming it, never a hang. ``hil.Reference`` publishes the reference of every tick it is offered
(``[scenario] kind = "process"``); ``hil.Plant(...).run(model)`` makes ``model`` (with
``measure(tick)`` and ``advance(tick, command, reference)``) the loop's plant
(``[plant] kind = "process"``).
"""

from ._hil import (
    Controller,
    LoopError,
    LoopInfo,
    Plant,
    Reference,
    ReferenceTick,
    Signal,
    Tick,
)

__all__ = [
    "Controller",
    "LoopError",
    "LoopInfo",
    "Plant",
    "Reference",
    "ReferenceTick",
    "Signal",
    "Tick",
]
