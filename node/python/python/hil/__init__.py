"""A controller of the user's in a hil loop.

``hil up`` starts the program in the controller's place (``[controller] kind = "process"``);
the program opens the loop and answers every tick::

    import hil

    with hil.Controller() as ctrl:
        q = ctrl.info.sensor_index("position_m")
        for tick in ctrl.ticks():
            ctrl.send(tick.k, [0.5 * -tick.sensor[q]])

The contract is the loop's own: in lockstep every tick waits for its command, in real time a
late command is a miss the plant counts; a dead peer ends ``ticks()`` with a ``LoopError``
naming it, never a hang.
"""

from ._hil import Controller, LoopError, LoopInfo, Signal, Tick

__all__ = ["Controller", "LoopError", "LoopInfo", "Signal", "Tick"]
