"""What a league law is designed with: gains in the plant's own units, and PID gains from poles.

A gain's range in a suite is *relative*: the league multiplies it by a scale
taken from the plant, so one range serves every plant, whatever its input
gain or speed. Per channel c, from the nominal plant, the sample period Ts and
the actuator limit u_max:

========================  ======================  =================================================
names                     scale                   what the relative value means
========================  ======================  =================================================
lam, reaching_gain, pole  1/Ts (rad/s)            a closed-loop pole, as a fraction of the sample rate
cutoff                    1/Ts (Hz)               a filter's cutoff, as a fraction of the sample rate
input_gain, alpha         b_c                     the guess b̄ as a factor of the nominal input gain
K, eta                    a_c = b_c·u_max         a share of the largest x^(n) the actuator can give
phi                       a_c·Ts                  how far s moves in one sample at full input
k1                        √(a_c/Ts)               super-twisting's k₁ (its k₂ ≈ k₁² scale)
k2                        a_c/Ts                  the change of the switching term per sample, as a_c
========================  ======================  =================================================

b_c is the diagonal entry B_cc of the nominal plant's input matrix at the
reference's start (b for one channel). Names not in the table (a user's own
law's) are absolute.

A law entry with ``design = "poles"`` is designed by pole placement on the
nominal integrator chain x^(n) = b̄·u (Ts → 0), from a pole ``pole`` (a) and
the guess ``input_gain`` (b̄) — its own ranges, not the gains':

- ``pid``, n = 2: a triple pole at −a: k_p = 3a²/b̄, k_i = a³/b̄, k_d = 3a/b̄;
  n = 1 (PI): a double pole: k_p = 2a/b̄, k_i = a²/b̄. With
  ``feedforward = true`` among its fixed keys (pid-ff) the feed-forward is
  1/b̄ (b̄ the nominal b without the design). A PID cannot place
  the poles of a third-order chain (no ẍ term), so it is not run on one.
- ``ipid``: the same poles on the ultra-local model y^(n) = F + α·u with
  α = b̄: k_p = 3a², k_i = a³, k_d = 3a (n = 2); k_p = 2a, k_i = a² (n = 1).
- ``computed_torque``: λ = a, n + 1 poles at −λ with its integral.

A PID's ``cutoff`` is its derivative filter; every other law's is the cutoff
of the sensor's filtered difference that estimates x^(n).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc.plants.channels import MultiChannelPlant

RATE = ("lam", "reaching_gain", "pole", "cutoff")
GAIN = ("input_gain", "alpha")
POLE_LAWS = ("pid", "ipid", "computed_torque")


@dataclass(frozen=True)
class Scale:
    """One channel's units: the sample period, the nominal input gain b and the actuator limit."""

    ts: float
    b: float
    u_limit: float

    @property
    def acceleration(self) -> float:
        """a = b·u_max: the largest x^(n) the actuator can give."""
        return self.b * self.u_limit

    def of(self, name: str) -> float:
        """The factor a relative value of ``name`` is multiplied by (1 for a name not in the table)."""
        a = self.acceleration
        return {**dict.fromkeys(RATE, 1.0 / self.ts), **dict.fromkeys(GAIN, self.b), "K": a, "eta": a,
                "phi": a * self.ts, "k1": math.sqrt(a / self.ts), "k2": a / self.ts}.get(name, 1.0)  # fmt: skip


def scales(plant: Any, references: Any, ts: float, u_limit: float) -> list[Scale]:
    """Each channel's :class:`Scale`: b_c = B_cc at the reference's start (the plant's gain for one channel)."""
    if not isinstance(plant, MultiChannelPlant):
        return [Scale(ts, float(plant.gain), u_limit)]
    x0 = np.concatenate([r.derivatives(0.0, n)[:n] for r, n in zip(references, plant.order, strict=True)])
    B = plant.B(0.0, x0)
    if np.any(np.diag(B) <= 0) or not np.all(np.isfinite(B)):
        raise ValueError(f"the plant's input matrix at the start must have a positive diagonal, got {B.tolist()}")
    return [Scale(ts, float(B[c, c]), u_limit) for c in range(plant.channels)]


def physical(values: dict[str, float], scale: Scale) -> dict[str, float]:
    """Relative values in one channel's units."""
    return {k: v * scale.of(k) for k, v in values.items()}


def pole_gains(law: str, n: int, pole: float, input_gain: float) -> dict[str, float]:
    """The gains of a ``design = "poles"`` law from its pole a (rad/s) and input-gain guess b̄ (see the module docstring).

    Examples
    --------
    >>> pole_gains("pid", 2, 10.0, 2.0)   # (s + 10)³ = s³ + 30 s² + 300 s + 1000, divided by b̄ = 2
    {'kp': 150.0, 'ki': 500.0, 'kd': 15.0}
    >>> pole_gains("pid", 1, 10.0, 2.0)   # (s + 10)² = s² + 20 s + 100
    {'kp': 10.0, 'ki': 50.0}
    >>> pole_gains("ipid", 2, 10.0, 2.0)
    {'alpha': 2.0, 'kp': 300.0, 'ki': 1000.0, 'kd': 30.0}
    """
    a, b = pole, input_gain
    if law == "computed_torque":
        return {"lam": a}
    if n not in (1, 2):
        raise ValueError(f"a {law} placed by poles needs a plant of order 1 or 2, got {n}")
    gains = {"kp": 2 * a, "ki": a * a} if n == 1 else {"kp": 3 * a * a, "ki": a**3, "kd": 3 * a}
    if law == "pid":
        return {k: v / b for k, v in gains.items()}
    if law == "ipid":
        return {"alpha": b, **gains}
    raise ValueError(f"design 'poles' is defined for {POLE_LAWS}, got law {law!r}")


def law_table(law: str, design: str | None, fixed: dict[str, Any], values: dict[str, float], n: int,
              scale: Scale) -> tuple[dict[str, Any], float | None]:  # fmt: skip
    """One channel's law table (its keys as a scenario names them) and the sensor's cutoff in Hz (None: the default).

    ``values`` are the relative design values of the search; ``fixed`` the
    entry's fixed keys (its numbers in the same units).
    """
    given = physical({**{k: v for k, v in fixed.items() if isinstance(v, int | float) and not isinstance(v, bool)},
                      **values}, scale)  # fmt: skip
    table = {**fixed, **given}
    cutoff = table.pop("cutoff", None)
    b = scale.b
    if design == "poles":
        pole, b = table.pop("pole"), table.pop("input_gain", scale.b)
        table.update(pole_gains(law, n, pole, b))
        if law == "computed_torque":
            table["integral"] = True
    if law == "pid":
        if fixed.get("feedforward") is True:  # pid-ff: x_d^(n)/b̄
            table["feedforward"] = 1.0 / b
        if cutoff is not None:
            table["derivative_filter"] = cutoff
        return table, None
    return table, cutoff


def at_edge(values: dict[str, float], ranges: dict[str, tuple[float, float]], share: float) -> list[tuple[str, str]]:
    """The (name, "low" | "high") of values within ``share`` of their range's log width from an end.

    Examples
    --------
    >>> at_edge({"a": 1.001, "b": 10.0, "c": 99.0}, {"a": (1.0, 100.0), "b": (1.0, 100.0), "c": (1.0, 100.0)}, 0.02)
    [('a', 'low'), ('c', 'high')]
    """
    out = []
    for k, v in values.items():
        lo, hi = ranges[k]
        width = math.log(hi / lo)
        if math.log(v / lo) <= share * width:
            out.append((k, "low"))
        elif math.log(hi / v) <= share * width:
            out.append((k, "high"))
    return out


def widened(ranges: dict[str, tuple[float, float]], edges: list[tuple[str, str]],
            factor: float) -> dict[str, tuple[float, float]]:  # fmt: skip
    """The ranges with each edge a value sits on moved out by ``factor``.

    Examples
    --------
    >>> widened({"a": (1.0, 100.0)}, [("a", "high")], 10.0)
    {'a': (1.0, 1000.0)}
    """
    out = dict(ranges)
    for k, side in edges:
        lo, hi = out[k]
        out[k] = (lo / factor, hi) if side == "low" else (lo, hi * factor)
    return out
