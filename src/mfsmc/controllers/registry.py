"""Control laws as plug-ins: one descriptor per law, and the registry that holds them.

A law is one module: a :class:`~mfsmc.controllers.base.SampledLaw` subclass whose
``kind`` is a :class:`LawKind`, plus one call of :func:`register`. The
descriptor says everything the rest of mfsmc needs of the law, so nothing
else is edited to add one:

- ``memory``: the names of what the law keeps between samples, in order; the
  index of each slot is generated (:class:`Layout`), never kept by hand.
  Slot 0 is u_{k-1}, the input the law fed back; the loops write the input
  actually applied there when an actuator feeds it back.
- ``carried``: the slots the step *reads* (the others it only writes, as its
  record of the sample); the batched loop carries just these between samples.
- ``terms``: the slots recorded at every sample as ``result.terms`` and shown
  by ``ctrl.terms``.
- ``sliding``: whether the law has a sliding variable s (its sliding surface's
  coefficients at ``surface_at`` of its parameters); only then do runs report
  ``s``, ``sdot`` and the sliding-condition metrics, and the law must have
  ``eta`` and a ``switching`` with a ``"phi"`` term.
- ``table`` and ``build``: its ``[controller]`` table in scenario files (a
  pydantic model with ``law = NAME``) and ``build(table, order, resolve)``,
  which makes the law from a checked table (``resolve("module:name", key)``
  imports a user's function the table names).
- ``channels``: whether the law's constructor takes a sequence of orders,
  one per channel, and makes a law over many channels
  (:class:`~mfsmc.controllers.channels.MultiChannelLaw`).
- ``batch_step`` (optional): ``step(p, memory, meas, ref, t, dt, n, variant)``,
  the step with the order and the law's :attr:`variant` as arguments: the
  batched loop passes both as compile-time constants (to unroll and
  vectorise), the single loop the order (its variant as a value, so that one
  loop serves every variant); without it the loops call the ordinary step.
- ``loop_step`` (optional): the single loop's form of ``batch_step``, where
  code run one sample at a time is best written otherwise than code run in
  vector lanes (the model-free law tests for unlimited actuators, a branch in
  the one, a cost in every lane of the other); the same numbers. Without it
  the single loop takes ``batch_step``.
- ``parameters`` and ``c_source`` (optional): the names of the parameter
  array's slots, and the step written in C99 for :func:`mfsmc.export_c`: a
  ``static inline mfsmc_real_t mfsmc_law_step(p, memory, meas, ref, t, dt)``
  that indexes ``p`` by ``P_<name>`` and ``memory`` by ``M_<name>`` (the
  export generates both enums from the layouts, and writes its constants with
  ``MFSMC_R(1.0)`` so that a float build stays in float; see
  :mod:`mfsmc.deploy.c`). A law without it cannot be exported.

The compiled step of every law has one signature,
``step(p, memory, meas, ref, t, dt) -> u``, over the law's parameter array
and memory array.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Layout:
    """Named slots of a flat array, their indices generated from their order.

    Examples
    --------
    >>> mem = Layout(("u_prev", "integral"))
    >>> mem.size, mem.index("integral"), mem.indices(("integral", "u_prev"))
    (2, 1, (1, 0))
    """

    names: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"slot names must be distinct, got {self.names}")

    @property
    def size(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """The index of slot ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no slot {name!r}; the slots are {self.names}") from None

    def indices(self, names: tuple[str, ...]) -> tuple[int, ...]:
        return tuple(self.index(n) for n in names)


@dataclass(frozen=True)
class LawKind:
    """What mfsmc needs of one control law (see the module docstring)."""

    name: str
    memory: Layout
    carried: tuple[str, ...]
    terms: tuple[str, ...]
    sliding: bool = False
    surface_at: int | None = None
    table: Any = None
    build: Callable[..., Any] | None = None
    batch_step: Callable[..., float] | None = None
    loop_step: Callable[..., float] | None = None
    channels: bool = False
    description: str = ""
    parameters: Layout | None = None
    c_source: str = ""

    def __post_init__(self) -> None:
        if not self.memory.names or self.memory.names[0] != "u_prev":
            raise ValueError(f"law {self.name!r}: memory slot 0 must be 'u_prev' (u_{{k-1}}), got {self.memory.names}")
        self.memory.indices(self.carried)
        self.memory.indices(self.terms)
        if self.sliding and (self.surface_at is None or "phi" not in self.terms or "w" not in self.terms):
            raise ValueError(f"law {self.name!r}: a sliding law needs surface_at and the terms 'phi' and 'w'")

    @property
    def term_slots(self) -> tuple[int, ...]:
        """The memory indices of the recorded terms."""
        return self.memory.indices(self.terms)

    @property
    def carried_slots(self) -> tuple[int, ...]:
        """The memory indices the step reads."""
        return self.memory.indices(self.carried)


def c_source(file: str) -> str:
    """The C99 text of a built-in law's step, ``mfsmc/controllers/c/<file>``."""
    from importlib.resources import files

    return (files("mfsmc.controllers") / "c" / file).read_text(encoding="utf-8")


ENTRY_POINTS = "mfsmc.laws"


class _Registry(Mapping[str, LawKind]):
    """The registered laws by name; a name not yet known is looked for among the installed packages'
    ``mfsmc.laws`` entry points (``name = "module:LawClass"``), whose loading registers it."""

    def __init__(self) -> None:
        self._kinds: dict[str, LawKind] = {}
        self._classes: dict[str, type] = {}

    def find(self, name: str) -> LawKind | None:
        """The law called ``name``, from the registry or from an installed package's entry point."""
        if name not in self._kinds:
            from importlib.metadata import entry_points

            for point in entry_points(group=ENTRY_POINTS):
                if point.name == name:
                    register(point.load())
        return self._kinds.get(name)

    def __getitem__(self, name: str) -> LawKind:
        return self._kinds[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._kinds)

    def __len__(self) -> int:
        return len(self._kinds)

    def law_class(self, name: str) -> type:
        return self._classes[name]


LAWS = _Registry()


def register(cls: type) -> type:
    """Register the law class ``cls`` (its ``kind`` names it): usable as a decorator.

    A name registered again is replaced (reloading a module, or a test's law).
    A registered law is in ``mfsmc.LAWS`` and scenario files name it by
    ``law = NAME``; the command line finds a law of another package through
    that package's ``mfsmc.laws`` entry point, or a scenario file names it
    by its module, ``law = "my_laws:MyLaw"``.
    """
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, LawKind):
        raise TypeError(f"{cls.__name__} must have a class attribute kind = LawKind(...)")
    LAWS._kinds[kind.name] = kind
    LAWS._classes[kind.name] = cls
    return cls
