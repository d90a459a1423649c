"""What every sampled law in mfsmc shares: the real-time step, its memory and its terms.

A law is a compiled function ``step(p, memory, meas, ref, t, dt) -> u`` over a
parameter array and a memory array, described by its
:class:`~mfsmc.controllers.registry.LawKind`. A :class:`SampledLaw` object owns
one parameter array and one memory array and runs that same compiled function
for real-time use; the simulator takes the function and arrays from it and
inlines the function in its loop.

Laws are immutable: their parameters are packed once, so a parameter changed
afterwards could not reach the compiled step. ``ctrl.replace(K=5.0)`` makes a
changed copy instead.
"""

from __future__ import annotations

import functools
import inspect
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from mfsmc._frozen import readonly
from mfsmc.controllers.registry import LawKind


ARM_AFTER = 64  # slow-path steps before the fast path is compiled
_VIEWS = ("_p", "_state", "_meas", "_ref")  # a single-channel law's buffers, views of its _work
_TRANSIENT = ("_fast", "_entry", "_calls")  # found again after a copy or a pickle


@functools.cache
def checked_step(step: Callable[..., float]) -> Any:
    """``step`` behind a check of one sample given as tuples: every value finite, loaded into the law's buffers.

    ``checked(work, n_p, n_memory, meas_tuple, ref_tuple, t, dt)`` reads the
    law's parameters, memory, measurement and reference buffers off one array
    ``work``, laid out in that order (a :class:`SampledLaw`'s ``_work``): one
    array to unbox per call instead of four. It returns the law's u_k, or
    leaves the memory alone and raises ValueError when a value is not finite
    (the caller's checks then say which).
    """
    import numba

    inner = step

    @numba.njit(error_model="numpy")
    def checked(work, n_p, n_memory, meas_values, ref_values, t, dt):  # type: ignore[no-untyped-def]
        width = len(meas_values)
        at = n_p + n_memory
        meas = work[at : at + width]
        ref = work[at + width : at + 2 * width]
        ok = True
        for i in range(width):
            a = meas_values[i]
            b = ref_values[i]
            ok = ok and math.isfinite(a) and math.isfinite(b)
            meas[i] = a
            ref[i] = b
        if not ok:
            raise ValueError("a value of the sample is not finite")
        return inner(work[:n_p], work[n_p:at], meas, ref, t, dt)

    return checked


class Terms(Mapping[str, float]):
    """A law's memory at the last sample, by slot name (``terms["s"]`` or ``terms.s``); ``u`` is u_{k-1}.

    Examples
    --------
    >>> from mfsmc import ModelFreeSMC
    >>> ctrl = ModelFreeSMC(1, lam=20.0, eta=0.1, reaching_gain=20.0)
    >>> _ = ctrl.step((0.1, 0.0), (0.0, 0.0))
    >>> round(ctrl.terms.s, 12), ctrl.terms["w"], ctrl.terms.u == ctrl.terms.u_prev
    (0.1, 0.1, True)
    """

    def __init__(self, names: tuple[str, ...], values: np.ndarray) -> None:
        self._values = {name: float(v) for name, v in zip(names, values, strict=True)}
        self._values["u"] = self._values["u_prev"]

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __getattr__(self, name: str) -> float:
        try:
            return self.__dict__["_values"][name]
        except KeyError:
            raise AttributeError(f"no term {name!r}; the terms are {list(self.__dict__['_values'])}") from None

    def __repr__(self) -> str:
        return "Terms(" + ", ".join(f"{k}={v:.6g}" for k, v in self._values.items()) + ")"


class SampledLaw(ABC):
    """Base of the sampled laws: real-time stepping over a compiled step function.

    A subclass sets ``kind`` (its :class:`~mfsmc.controllers.registry.LawKind`)
    and ``order``, and defines :meth:`_parameters`, :attr:`compiled_step` and
    :meth:`kernel_key`; a sliding law also has ``lam``, ``eta`` and a
    ``switching``. Its constructor ends with ``super().__init__()``.
    """

    kind: ClassVar[LawKind]
    order: int
    _fast: Any = None  # the checked step's machine code, once armed (see step)
    u_limits: tuple[float, float] | None = None
    band_follows_w: ClassVar[bool] = False  # whether quasi_sliding_gain reads max |w| (else it is fixed before the run)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is None:
            return
        signature = inspect.signature(init)

        @functools.wraps(init)
        def recording_init(self: SampledLaw, *args: Any, **kw: Any) -> None:
            init(self, *args, **kw)
            if type(self) is cls:  # the outermost constructor: its arguments make replace()
                bound = signature.bind(self, *args, **kw)
                bound.apply_defaults()
                arguments = {k: readonly(v) for k, v in list(bound.arguments.items())[1:]}  # the caller's arrays copied
                object.__setattr__(self, "_arguments", arguments)

        cls.__init__ = recording_init  # type: ignore[method-assign]

    def __init__(self) -> None:
        p, memory, width = self._parameters(), self.initial_state(), self.order + 1
        # The parameters, the memory and one sample's measurement and reference, views of one array:
        # the fast path of step() then passes one array to the compiled code, not four.
        self._work = np.zeros(p.size + memory.size + 2 * width)
        self._sizes = (p.size, memory.size, width, width)
        self._split()
        self._p[:] = p
        self._state[:] = memory
        self._needs = self._needs_dt()
        self._freeze()

    def _freeze(self) -> None:
        """Make the law immutable: its public arrays become read-only copies, and no attribute can be set or deleted.

        An array edited in place would be shown by ``repr`` and carried by
        :meth:`replace` while the compiled step kept the old values.
        """
        for name, value in list(self.__dict__.items()):
            if not name.startswith("_") and isinstance(value, np.ndarray):
                self.__dict__[name] = readonly(value)
        self._frozen = True

    def _split(self) -> None:
        """The parameter, memory, measurement and reference buffers as views of ``_work``."""
        views = np.split(self.__dict__["_work"], np.cumsum(self.__dict__["_sizes"][:-1]))
        self.__dict__.update(zip(_VIEWS, views, strict=True))

    def __getstate__(self) -> dict[str, Any]:
        """What a copy or a pickle keeps: not the machine code's entry points (the copy compiles or finds its own)."""
        state = {k: v for k, v in self.__dict__.items() if k not in _TRANSIENT}
        if "_work" in state:
            for name in _VIEWS:
                del state[name]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A copy has buffers of its own (even a shallow one: two laws stepping one memory would corrupt both)."""
        self.__dict__.update({k: (v.copy() if k.startswith("_") else readonly(v)) if isinstance(v, np.ndarray) else v
                              for k, v in state.items()})  # fmt: skip
        if "_work" in state:
            self._split()

    def _buffers(self, width: int) -> None:
        """The buffers one sample's measurement and reference are loaded into."""
        self._meas = np.zeros(width)
        self._ref = np.zeros(width)

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__} is immutable (its parameters are compiled in): "
                                 f"ctrl.replace({name}=...) makes a changed copy")  # fmt: skip
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"{type(self).__name__} is immutable (its parameters are compiled in): "
                                 f"{name} cannot be deleted")  # fmt: skip
        object.__delattr__(self, name)

    def replace(self, **changes: Any) -> SampledLaw:
        """A copy with some constructor arguments changed, checked as the constructor checks them.

        Examples
        --------
        >>> from mfsmc import ModelFreeSMC
        >>> ModelFreeSMC(2, lam=20.0, eta=0.1).replace(K=5.0).K
        5.0
        """
        arguments = self._arguments
        unknown = sorted(set(changes) - set(arguments))
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter(s) {unknown}; it has {sorted(arguments)}")
        return type(self)(**{**arguments, **changes})

    # -- what a law defines ------------------------------------------------
    @abstractmethod
    def _parameters(self) -> np.ndarray:
        """The flat parameter array read by :meth:`compiled_step`."""

    @property
    @abstractmethod
    def compiled_step(self) -> Callable[..., float]:
        """The compiled step ``(p, memory, meas, ref, t, dt) -> u``."""

    @abstractmethod
    def kernel_key(self) -> tuple[object, ...]:
        """What identifies the compiled step, for caching compiled loops."""

    def _initial_memory(self, memory: np.ndarray) -> None:
        """Set the memory at k = 0 beyond zeros (u_{-1} = 0 already)."""

    @property
    def variant(self) -> int:
        """A code the batched loop compiles in (the switching function of a sliding law; else 0)."""
        return 0

    @property
    def carried_slots(self) -> tuple[int, ...]:
        """The memory slots this law's step reads (its kind's; a law may name fewer for its variant)."""
        return self.kind.carried_slots

    def quasi_sliding_gain(self, w: np.ndarray) -> float:
        """The switching gain that sets the width 2·gain·Ts of a sign law's quasi-sliding band.

        ``w`` is the run's switching term; a law may use it only through
        max |w| (so a run streamed in pieces can pass that alone).
        """
        return 0.0

    # -- shared machinery ------------------------------------------------------
    def to_nlsys(self, ts: float, name: str | None = None) -> Any:
        """The law as a discrete-time python-control ``NonlinearIOSystem`` sampled every ``ts`` (needs python-control).

        Its inputs are the measurement then the reference, named as a run's
        columns (``x0`` … ``xn``, ``xd0`` … ``xdn``; ``_i`` after each for channel
        i of many), its outputs the inputs u (``u``, or ``u_1`` …), its states the
        law's memory by slot name. Each update runs the law's compiled step;
        start it from ``initial_state=ctrl.initial_state()``.

        Examples
        --------
        >>> import control, numpy as np
        >>> from mfsmc import TDC
        >>> law = TDC(1, lam=5.0, input_gain=2.0)
        >>> sys = law.to_nlsys(1e-3)
        >>> sys.input_labels, sys.output_labels, sys.isdtime()
        (['x0', 'x1', 'xd0', 'xd1'], ['u'], True)
        >>> samples = np.array([[0.1, 0.1], [0.4, 0.0], [0.0, 0.0], [0.0, 0.0]])   # x, ẋ, x_d, ẋ_d at t = 0, Ts
        >>> r = control.input_output_response(sys, np.array([0.0, 1e-3]), samples, initial_state=law.initial_state())
        >>> r.outputs[0].tolist()   # −(ẋ − ẋ_d)/b̄ from u_{-1} = 0, then from u_0 = −0.2
        [-0.2, -0.2]
        """
        from mfsmc._optional import require
        from mfsmc._validation import check_positive

        ct = require("control", "control", "to_nlsys")
        ts = check_positive("ts", ts)
        orders = self.order if isinstance(self.order, tuple) else (self.order,)
        many = isinstance(self.order, tuple)
        m, width = len(orders), self._meas.shape[0]
        step, p = self.compiled_step, self.parameters

        def run(t: float, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
            memory = np.array(x, dtype=np.float64)
            values = np.asarray(u, dtype=np.float64)
            meas, ref, out = np.ascontiguousarray(values[:width]), np.ascontiguousarray(values[width:]), np.zeros(m)
            if many:
                step(p, memory, meas, ref, float(t), ts, out)
            else:
                out[0] = step(p, memory, meas, ref, float(t), ts)
            return memory, out

        def label(stem: str, i: int) -> str:
            return f"{stem}_{i + 1}" if many else stem

        inputs = [label(f"{kind}{j}", i) for kind in ("x", "xd") for i, n in enumerate(orders) for j in range(n + 1)]
        states = [label(slot, i) for i in range(m) for slot in self.kind.memory.names]
        return ct.nlsys(lambda t, x, u, params: run(t, x, u)[0], lambda t, x, u, params: run(t, x, u)[1],
                        inputs=inputs, outputs=[label("u", i) for i in range(m)], states=states, dt=ts,
                        name=name or self.kind.name)  # fmt: skip

    @property
    def parameters(self) -> np.ndarray:
        """A read-only copy of the parameter array."""
        p = self._p.copy()
        p.flags.writeable = False
        return p

    @property
    def coefficients(self) -> np.ndarray:
        """The sliding surface's C(n-1, i)·λ^i, i = 0 … n-1 (eq. 41); empty for a law without one."""
        at = self.kind.surface_at
        return np.zeros(0) if at is None else self._p[at : at + self.order].copy()

    def initial_state(self) -> np.ndarray:
        """The memory at k = 0: u_{-1} = 0 and what the law starts from."""
        memory = np.zeros(self.kind.memory.size)
        self._initial_memory(memory)
        return memory

    def reset(self) -> None:
        """Clear the memory: the next step behaves exactly like the first."""
        self._state[:] = self.initial_state()

    def step(self, meas: Sequence[float], ref: Sequence[float], t: float = 0.0, dt: float | None = None) -> float:
        """Run the law for one sample and return the input to apply.

        Parameters
        ----------
        meas : sequence of float
            The measured ``(x, ẋ, …, x^(n))`` at this sample (length n+1).
            The highest derivative is read under the input still held from the
            last sample.
        ref : sequence of float
            The desired ``(x_d, ẋ_d, …, x_d^(n))`` (length n+1).
        t : float, optional
            Sample time, for laws whose model depends on time.
        dt : float, optional
            Time since the last sample. Required by laws whose memory evolves in
            time (the boundary layer's width φ); other laws ignore it.

        Returns
        -------
        float
            The input u_k, within ``u_limits`` when they are set. It is held
            until the next call.
        """
        fast = self._fast
        if fast is not None:  # one compiled call checks, loads and steps; anything unusual takes the path below
            if type(meas) is list:
                meas = tuple(meas)
            if type(ref) is list:
                ref = tuple(ref)
            if dt is None:
                step_dt = -1.0 if self._needs else 0.0
            else:
                step_dt = dt if type(dt) is float and 0.0 < dt < math.inf else -1.0
            if step_dt >= 0.0 and type(meas) is tuple and type(ref) is tuple:
                try:
                    return fast(meas, ref, t if type(t) is float else float(t), step_dt)  # type: ignore[no-any-return]
                except (TypeError, ValueError):
                    pass  # a value that is not a finite number, or the wrong number of them: named below
        dt = self._take(meas, ref, dt)
        u = self._call(self._p, self._state, self._meas, self._ref, float(t), dt)
        self._arm_fast()
        return u  # type: ignore[no-any-return]

    def _arm_fast(self) -> None:
        """After ARM_AFTER steps: the checked step's machine code, called past Numba's dispatcher from then on.

        Compiling it takes a few tenths of a second, worth it only to a loop
        that calls ``step`` many times; a few calls never pay it.
        """
        calls = self.__dict__.get("_calls", 0) + 1
        object.__setattr__(self, "_calls", calls)
        if calls < ARM_AFTER or "_fast" in self.__dict__ or not hasattr(self.compiled_step, "overloads"):
            return
        checked = checked_step(self.compiled_step)
        size = self._meas.shape[0]
        sample = (0.0,) * size
        n_p, n_memory = self._p.size, self._state.size
        checked(self._work.copy(), n_p, n_memory, sample, sample, 0.0, 0.0)  # compiles; the law is untouched
        entry = next((c.entry_point for sig, c in checked.overloads.items()
                      if getattr(sig[3], "count", None) == size and hasattr(c, "entry_point")), None)  # fmt: skip
        fast = None if entry is None else functools.partial(entry, self._work, n_p, n_memory)  # step() passes the sample
        object.__setattr__(self, "_fast", fast)

    @property
    def _call(self) -> Callable[..., Any]:
        """The compiled step, called past Numba's dispatcher once it is compiled for these arrays.

        The dispatcher works out the argument types at every call, a third of
        a real-time step's cost; the machine code it found is called directly
        from the second step on (the arrays and their types never change).
        """
        found = self.__dict__.get("_entry")
        if found is not None:
            return found  # type: ignore[no-any-return]
        step = self.compiled_step
        for signature, compiled in getattr(step, "overloads", {}).items():
            arrays = signature[:4]
            if all(getattr(a, "layout", "") == "C" and getattr(a, "ndim", 0) == 1 for a in arrays):
                entry = getattr(compiled, "entry_point", None)
                if entry is not None:
                    object.__setattr__(self, "_entry", entry)
                    return entry  # type: ignore[no-any-return]
        return step

    def _take(self, meas: Sequence[float], ref: Sequence[float], dt: float | None) -> float:
        """Check and load one sample's measurement and reference; the dt to pass (0.0 when none is needed)."""
        self._load("meas", meas, self._meas)
        self._load("ref", ref, self._ref)
        return self._dt(dt)

    def _dt(self, dt: float | None) -> float:
        if dt is None:
            if self._needs:
                raise ValueError(f"dt is required by {self._needs} (the time since the last sample, > 0)")
            return 0.0
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        return float(dt)

    def _needs_dt(self) -> str:
        """What in the law needs dt ('' for nothing)."""
        switching = getattr(self, "switching", None)
        return "switching='boundary_layer'" if switching is not None and switching.name == "boundary_layer" else ""

    def _load(self, name: str, values: Sequence[float], buffer: np.ndarray) -> None:
        size = buffer.shape[0]
        try:
            length = len(values)
        except TypeError:
            raise TypeError(f"{name} must be a sequence of {size} numbers (x … x^(n)), got {values!r}") from None
        if length != size:
            raise ValueError(f"{name} must have length order + 1 = {size}, got {length}")
        for i in range(size):
            try:
                v = float(values[i])
            except (TypeError, ValueError):
                raise TypeError(f"{name}[{i}] must be a number, got {values[i]!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"{name}[{i}] must be finite, got {v}")
            buffer[i] = v

    @property
    def terms(self) -> Terms:
        """The law's memory at the last sample, by name (all 0 before the first step but what it starts from)."""
        return Terms(self.kind.memory.names, self._state)

    @property
    def u(self) -> float:
        """The input applied at the last sample, u_{k-1} of the next one."""
        return float(self._state[0])

    def set_applied(self, u: float) -> None:
        """Tell the law the input actually applied since its last step: the u_{k-1} its next step reads.

        By default that is the law's own output. Where the actuator does not
        apply it — a motor that lags, saturates or is rebuilt from measured
        rotor speeds — time-delay estimation needs the input that produced the
        measurement, f̂ = x^(n)_meas − b̄·u_{k-1}.

        Examples
        --------
        >>> from mfsmc import ModelFreeSMC
        >>> ctrl = ModelFreeSMC(1, lam=20.0, eta=0.1)
        >>> ctrl.set_applied(0.5)
        >>> ctrl.u, ctrl.step((0.0, 0.0), (0.0, 0.0))   # u_k = u_{k-1} − (ṡ + w)/b̄ = 0.5
        (0.5, 0.5)
        """
        v = float(u)
        if not math.isfinite(v):
            raise ValueError(f"u must be a finite number, got {u!r}")
        self._state[0] = v


class SlidingModeLaw(SampledLaw):
    """A law with a sliding variable s (eq. 41): ``lam``, ``eta``, a ``switching`` and the memory slots s, ṡ, φ, w."""

    lam: float
    eta: float
    switching: Any

    @property
    def variant(self) -> int:
        return int(self.switching.code)

    def _initial_memory(self, memory: np.ndarray) -> None:
        phi = self.switching.initial_phi(self.lam, self.eta)
        memory[self.kind.memory.index("phi_next")] = memory[self.kind.memory.index("phi")] = phi

    @property
    def s(self) -> float:
        """s at the last sample."""
        return float(self._state[self.kind.memory.index("s")])

    @property
    def sdot(self) -> float:
        """ṡ at the last sample, from the measurements."""
        return float(self._state[self.kind.memory.index("sdot")])

    @property
    def phi(self) -> float:
        """Layer width φ used at the last sample."""
        return float(self._state[self.kind.memory.index("phi")])
