from collections.abc import Iterator, Sequence
from os import PathLike
from types import TracebackType
from typing import Protocol

class LoopError(RuntimeError):
    """The loop broke (a peer died or fell silent, a sample broke the contract), or it could
    not be opened (the program was not started by ``hil up``, the loop file is wrong)."""

class Signal:
    """One signal of a stream: its name, unit (from the name's suffix) and index."""

    @property
    def name(self) -> str: ...
    @property
    def unit(self) -> str: ...
    @property
    def index(self) -> int: ...

class LoopInfo:
    """The resolved plan of the loop, as a program in one of its places needs it."""

    @property
    def name(self) -> str: ...
    @property
    def realtime(self) -> bool: ...
    @property
    def rate_hz(self) -> float: ...
    @property
    def dt_s(self) -> float: ...
    @property
    def ticks(self) -> int: ...
    @property
    def rig(self) -> str: ...
    @property
    def sensor(self) -> list[Signal]: ...
    @property
    def reference(self) -> list[Signal]: ...
    @property
    def command(self) -> list[Signal]: ...
    @property
    def inputs(self) -> int:
        """How many leading command signals the plant applies (the rig's inputs)."""
    @property
    def parameters(self) -> list[Signal]:
        """What the loop may change in this program (``hil set ctrl.<name>``, ``ref.<name>``)."""
    @property
    def rig_parameters(self) -> dict[str, float]:
        """The rig's numbers by their key in its ``[rig]`` section (``mass_kg``; in a list,
        ``effects.0.gain``), defaults filled in."""
    def sensor_index(self, name: str) -> int | None: ...
    def reference_index(self, name: str) -> int | None: ...
    def command_index(self, name: str) -> int | None: ...
    def rig_parameter(self, path: str) -> float | None: ...

class Tick:
    """Sensor k and reference k."""

    @property
    def k(self) -> int:
        """The tick the command must name."""
    @property
    def time_s(self) -> float: ...
    @property
    def sensor(self) -> tuple[float, ...]: ...
    @property
    def reference(self) -> tuple[float, ...]: ...

class Controller:
    """A process in the controller's place: from the environment ``hil up`` gives it, or, started
    by hand, from ``loop_file``."""

    def __init__(self, loop_file: str | PathLike[str] | None = None) -> None: ...
    @property
    def info(self) -> LoopInfo: ...
    def next(self) -> Tick | None:
        """Sensor k and reference k once both are there; ``None`` when the loop has ended."""
    def ticks(self) -> Iterator[Tick]:
        """Every tick until the loop ends."""
    def __iter__(self) -> Iterator[Tick]: ...
    def __next__(self) -> Tick: ...
    def parameter(self, name: str) -> float:
        """The value of the declared parameter ``name`` at the current tick (``KeyError`` for
        one the loop file does not declare)."""
    def send(self, tick: int, command: Sequence[float]) -> None:
        """Command ``tick``: the command's signals in the order of ``info.command``."""
    def close(self) -> None:
        """Writes the process's report; closing before the loop's end ends the command
        stream, saying so."""
    def __enter__(self) -> Controller: ...
    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None: ...

class ReferenceTick:
    """The tick whose reference the generator publishes next."""

    @property
    def k(self) -> int:
        """The tick the reference must name."""
    @property
    def time_s(self) -> float: ...
    @property
    def sensor(self) -> tuple[float, ...]:
        """The latest sensor sample seen (tick ``sensor_tick``, at most the lookahead behind)."""
    @property
    def sensor_tick(self) -> int: ...

class Reference:
    """A process in the reference generator's place (``[scenario] kind = "process"``): it is
    offered every tick ahead of the loop, by the lookahead, and publishes its reference."""

    def __init__(self, loop_file: str | PathLike[str] | None = None) -> None: ...
    @property
    def info(self) -> LoopInfo: ...
    def next(self) -> ReferenceTick | None:
        """The next tick to publish, once the loop lets it; ``None`` when the loop has ended."""
    def ticks(self) -> Iterator[ReferenceTick]: ...
    def __iter__(self) -> Iterator[ReferenceTick]: ...
    def __next__(self) -> ReferenceTick: ...
    def parameter(self, name: str) -> float: ...
    def send(self, tick: int, reference: Sequence[float]) -> None:
        """Reference ``tick``: the reference's signals in the order of ``info.reference``."""
    def close(self) -> None: ...
    def __enter__(self) -> Reference: ...
    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None: ...

class PlantModel(Protocol):
    """What ``Plant.run`` drives: sensor k from the state at t_k, then command k (the rig's
    inputs, ``info.inputs`` of them) and reference k over [t_k, t_k+1)."""

    def measure(self, tick: int) -> Sequence[float]: ...
    def advance(
        self, tick: int, command: tuple[float, ...], reference: tuple[float, ...]
    ) -> None: ...

class Plant:
    """A process in the plant's place (``[plant] kind = "process"``), the loop's clock master."""

    def __init__(self, loop_file: str | PathLike[str] | None = None) -> None: ...
    @property
    def info(self) -> LoopInfo: ...
    def run(self, model: PlantModel) -> None:
        """Runs the loop with ``model`` to its end; a ``LoopError`` names what ended it
        otherwise (an exception of the model, with its tick)."""
