from collections.abc import Iterator, Sequence
from os import PathLike
from types import TracebackType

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
    """The resolved plan of the loop, as a controller needs it."""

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
    def parameters(self) -> list[Signal]:
        """What the loop may change in this controller (``hil set ctrl.<name>``)."""
    def sensor_index(self, name: str) -> int | None: ...
    def reference_index(self, name: str) -> int | None: ...
    def command_index(self, name: str) -> int | None: ...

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
