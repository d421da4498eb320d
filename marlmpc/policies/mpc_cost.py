"""How an MPC actor's network outputs become the MPC's cost: one piece of data per model.

A :class:`CostParameterization` is a tuple of named :class:`CostGroup` s, each covering some
components of y = [x, u] (states first, then controls). Every network output passes through
a sigmoid s in (0, 1); per group:

* weights ``W = 10^(lo + s (hi - lo))`` with ``weight_log10 = (lo, hi)``;
* references, by ``reference``:
  - ``"relative"``: the MPC's current state plus an offset ``lo + s (hi - lo)``;
  - ``"absolute"``: ``lo + s (hi - lo)`` in the frame the env gives the MPC state in;
  - ``"box"``: controls only, ``lo + s (hi - lo)`` over the agent's action box;
* ``stages``: ``"stagewise"`` (one set per stage k < N and one terminal set of the state
  components) or ``"shared"`` (one set for every stage and the terminal cost);
* ``weight_init`` / ``reference_init`` (optional): the untrained actor's value, in physical
  units (log10 of the weight; the reference, or the offset of a relative one). When any
  group sets one, the network's output layer starts at zero weights and its bias encodes
  every group's initial value (0.5 of the range where none is set), so the untrained actor
  is exactly that prior, whatever it observes.

``DEFAULT_COSTS`` holds the published parameterizations (the authors' leap-c actors) and
:func:`with_overrides` changes fields of named groups, e.g. from a preset.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

Reference = Literal["relative", "absolute", "box"]
Stages = Literal["stagewise", "shared"]
Range = tuple[float, ...]


@dataclass(frozen=True)
class CostGroup:
    """One named group of cost components (see the module docstring).

    Attributes:
        components: indices into y = [x, u].
        weight_log10: (lo, hi) of log10 of the diagonal weights.
        reference: "relative", "absolute" or "box".
        reference_low, reference_high: per component (or one value for all) bounds of the
            reference ("absolute"), of the offset ("relative"); ignored for "box".
        stages: "stagewise" or "shared".
        weight_init: untrained log10 weight (one value or per component), or None.
        reference_init: untrained reference / offset (one value or per component), or None.
    """

    components: tuple[int, ...]
    weight_log10: tuple[float, float]
    reference: Reference
    reference_low: Range = (0.0,)
    reference_high: Range = (0.0,)
    stages: Stages = "stagewise"
    weight_init: Range | None = None
    reference_init: Range | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        k = len(self.components)
        for name in ("reference_low", "reference_high", "weight_init", "reference_init"):
            value = getattr(self, name)
            if value is None:
                continue
            value = tuple(float(v) for v in np.atleast_1d(np.asarray(value, float)))
            if len(value) == 1:
                value = value * k
            if len(value) != k:
                raise ValueError(f"{name} has {len(value)} entries for {k} components")
            set_(self, name, value)
        set_(self, "components", tuple(int(c) for c in self.components))
        set_(self, "weight_log10", tuple(float(v) for v in self.weight_log10))
        lo, hi = self.weight_log10
        if not lo < hi:
            raise ValueError(f"weight_log10 needs lo < hi, got {self.weight_log10}")
        if self.reference not in ("relative", "absolute", "box"):
            raise ValueError(
                f"reference must be 'relative', 'absolute' or 'box', got {self.reference!r}"
            )
        if self.stages not in ("stagewise", "shared"):
            raise ValueError(f"stages must be 'stagewise' or 'shared', got {self.stages!r}")
        if self.reference != "box" and any(
            a >= b for a, b in zip(self.reference_low, self.reference_high, strict=True)
        ):
            raise ValueError(
                f"reference_low {self.reference_low} must lie below {self.reference_high}"
            )
        if self.weight_init is not None and not all(lo < w < hi for w in self.weight_init):
            raise ValueError(f"weight_init {self.weight_init} must lie inside {self.weight_log10}")


CostParameterization = dict[str, CostGroup]

_PI = float(np.pi)


def _quadrotor(stages: Stages, attitude: tuple[float, float, float]) -> CostParameterization:
    """[px, py, pz (m), roll, pitch, yaw (rad), vx, vy, vz (m/s), rpy rates (rad/s)] then
    [roll, pitch, yaw (rad), thrust (N)] commands; absolute attitude references within
    +-``attitude``."""
    position = dict(weight_log10=(-1.0, 2.0), reference="relative", stages=stages)
    velocity = dict(weight_log10=(-1.0, 2.0), reference="absolute", stages=stages)
    offset = dict(reference_low=(-0.25,), reference_high=(0.25,))
    return {
        "position_xy": CostGroup((0, 1), **offset, **position),
        "position_z": CostGroup((2,), **offset, **position),
        "attitude": CostGroup(
            (3, 4, 5),
            weight_log10=(-2.0, 1.0),
            reference="absolute",
            reference_low=tuple(-a for a in attitude),
            reference_high=attitude,
            stages=stages,
        ),
        "velocity_xy": CostGroup((6, 7), reference_low=(-5.0,), reference_high=(5.0,), **velocity),
        "velocity_z": CostGroup((8,), reference_low=(-5.0,), reference_high=(5.0,), **velocity),
        "body_rates": CostGroup(
            (9, 10, 11),
            weight_log10=(-1.0, 1.0),
            reference="absolute",
            reference_low=(-10.0,),
            reference_high=(10.0,),
            stages=stages,
        ),
        "controls": CostGroup(
            (12, 13, 14, 15), weight_log10=(-1.0, 1.0), reference="box", stages=stages
        ),
    }


def _rover() -> CostParameterization:
    """[x, y (m), theta (rad), vx, vy (m/s, body), omega (rad/s)] then [vx, vy, omega]
    commands; one cost for all stages (the authors' X3 actor)."""
    shared: dict[str, Any] = dict(stages="shared")
    return {
        "position_xy": CostGroup((0, 1), (-2.0, 2.0), "relative", (-0.25,), (0.25,), **shared),
        "heading": CostGroup((2,), (-2.0, 1.0), "absolute", (-_PI,), (_PI,), **shared),
        "velocity": CostGroup(
            (3, 4, 5), (-2.0, 1.0), "absolute", (-1.0, -1.0, -5.0), (1.0, 1.0, 5.0), **shared
        ),
        "controls": CostGroup((6, 7, 8), (-2.0, 1.0), "box", **shared),
    }


DEFAULT_COSTS: dict[str, CostParameterization] = {
    "quadrotor": _quadrotor("stagewise", (0.2, 0.2, 0.1)),
    "quadrotor_shared": _quadrotor("shared", (_PI, _PI / 2, _PI)),
    "rover": _rover(),
}
"""Published parameterizations by name: the pursuit-evasion evader ("quadrotor": stage-wise
over N = 2, attitude references within the evader's command box, as in the published run),
the landing drone ("quadrotor_shared": one cost for all stages, attitude references over
the full range, as the authors' quaternion references) and the rover."""


def with_overrides(
    cost: CostParameterization, overrides: dict[str, dict[str, Any]] | None, name: str = "cost"
) -> CostParameterization:
    """``cost`` with the fields of named groups replaced, e.g. ``{"position_xy":
    {"reference": "absolute", "reference_low": [-0.5], "reference_high": [0.5]}}``.

    Groups ``cost`` lacks are skipped (one override mapping serves agents of different
    models); unknown field names raise, naming them.
    """
    out = dict(cost)
    fields = {f.name for f in dataclasses.fields(CostGroup)} - {"components"}
    for group, changes in (overrides or {}).items():
        if not isinstance(changes, dict):
            raise TypeError(f"{name}[{group!r}] must be a mapping of fields, got {changes!r}")
        unknown = sorted(set(changes) - fields)
        if unknown:
            raise KeyError(f"{name}[{group!r}]: unknown fields {unknown}; known: {sorted(fields)}")
        if group in out:
            plain = {k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()}
            out[group] = dataclasses.replace(out[group], **plain)
    return out


@dataclass(frozen=True, eq=False)
class CostLayout:
    """Where each MPC cost entry comes from in the network's output vector (numpy, fixed
    when the actor is built). P = number of network outputs.

    Attributes:
        n_params: P.
        ref_index, w_index: (N, ny) output index of each stage's reference / weight.
        ref_index_N, w_index_N: (nx,) output index of each terminal reference / weight.
        relative: (ny,) bool, reference = current state + offset.
        ref_low, ref_high: (ny,) reference (offset) bounds; controls' are the action box.
        w_low, w_high: (ny,) log10 weight bounds.
        init_sigmoid: (P,) sigmoid value of each output in the untrained actor, or None
            (no group sets an initial value).
    """

    n_params: int
    ref_index: np.ndarray
    w_index: np.ndarray
    ref_index_N: np.ndarray
    w_index_N: np.ndarray
    relative: np.ndarray
    ref_low: np.ndarray
    ref_high: np.ndarray
    w_low: np.ndarray
    w_high: np.ndarray
    init_sigmoid: np.ndarray | None


def build_layout(
    cost: CostParameterization,
    nx: int,
    nu: int,
    horizon: int,
    u_lower: np.ndarray,
    u_upper: np.ndarray,
) -> CostLayout:
    """Output layout of ``cost`` for an MPC with nx states, nu controls, horizon N.

    Raises:
        ValueError: a group names a component outside [x, u], the groups do not cover every
            component of [x, u] exactly once, a "box" group holds states, or a relative group
            holds controls.
    """
    ny = nx + nu
    for gname, g in cost.items():
        outside = [c for c in g.components if not 0 <= c < ny]
        if outside:
            raise ValueError(
                f"cost group {gname!r} has components {outside} outside y = [x, u] of"
                f" {nx} states and {nu} controls (indices 0..{ny - 1})"
            )
    seen = sorted(c for g in cost.values() for c in g.components)
    if seen != list(range(ny)):
        raise ValueError(
            f"cost groups must cover components 0..{ny - 1} once each; got {seen} from"
            f" {sorted(cost)}"
        )
    relative = np.zeros(ny, bool)
    ref_low, ref_high = np.zeros(ny), np.zeros(ny)
    w_low, w_high = np.zeros(ny), np.zeros(ny)
    ref_index, w_index = np.zeros((horizon, ny), int), np.zeros((horizon, ny), int)
    ref_index_N, w_index_N = np.zeros(nx, int), np.zeros(nx, int)
    ref_init, w_init = [], []
    any_init = False
    # References first (group by group), then weights.
    counter = 0
    for kind in ("reference", "weight"):
        for gname, g in cost.items():
            comps = np.asarray(g.components)
            states = comps[comps < nx]
            if g.reference == "box" and len(states):
                raise ValueError(f"group {gname!r}: a 'box' reference needs control components")
            if g.reference == "relative" and len(states) < len(comps):
                raise ValueError(f"group {gname!r}: relative references need state components")
            if kind == "reference":
                if g.reference == "box":
                    lo, hi = u_lower[comps - nx], u_upper[comps - nx]
                else:
                    lo, hi = np.asarray(g.reference_low), np.asarray(g.reference_high)
                ref_low[comps], ref_high[comps] = lo, hi
                relative[comps] = g.reference == "relative"
                init = g.reference_init
                s_init = 0.5 if init is None else (np.asarray(init) - lo) / (hi - lo)
                stage_idx, term_idx, sink = ref_index, ref_index_N, ref_init
            else:
                lo, hi = g.weight_log10
                w_low[comps], w_high[comps] = lo, hi
                init = g.weight_init
                s_init = 0.5 if init is None else (np.asarray(init) - lo) / (hi - lo)
                stage_idx, term_idx, sink = w_index, w_index_N, w_init
            any_init |= init is not None
            s_init = np.broadcast_to(np.asarray(s_init, float), comps.shape)
            k = len(comps)
            if g.stages == "shared":
                ids = counter + np.arange(k)
                stage_idx[:, comps] = ids
                term_idx[states] = ids[comps < nx]
                sink.append(s_init)
                counter += k
            else:
                for stage in range(horizon):
                    stage_idx[stage, comps] = counter + np.arange(k)
                    sink.append(s_init)
                    counter += k
                term_idx[states] = counter + np.arange(len(states))
                sink.append(s_init[comps < nx])
                counter += len(states)
    init_sigmoid = None
    if any_init:
        init_sigmoid = np.concatenate(ref_init + w_init)
        if not ((init_sigmoid > 0) & (init_sigmoid < 1)).all():
            raise ValueError("an initial reference lies outside its group's range")
    return CostLayout(
        n_params=counter,
        ref_index=ref_index,
        w_index=w_index,
        ref_index_N=ref_index_N,
        w_index_N=w_index_N,
        relative=relative,
        ref_low=ref_low,
        ref_high=ref_high,
        w_low=w_low,
        w_high=w_high,
        init_sigmoid=init_sigmoid,
    )
