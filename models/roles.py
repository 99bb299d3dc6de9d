"""The roles a filter gives a DBN's variables: the hidden state with its transition, the state's
observation, the inputs, an agent's action that modulates the transition (the coach models of
chapters 6-7); and the families whose densities a filter needs.

>>> from models.dbn import DBN
>>> m = DBN(plates={"l": 3}, roles={"q": "observed"}).add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]")
>>> model_roles(m)
ModelRoles(state='x', observation='q', inputs=(), input_offset=0, plate='l', action=None)
>>> families(m)
{'x': 'x[t+1,l] | x[t,l]', 'q': 'q[t,l] | x[t,l]'}
>>> state_lines(m, "x")
('x[t,l] -- x[t,l+1]',)
"""

from __future__ import annotations

from dataclasses import dataclass

from models.dbn import DBN
from models.errors import ModelSpecError

__all__ = ["ModelRoles", "RoleError", "model_roles", "families", "state_lines"]


class RoleError(ModelSpecError):
    """The model has no variable a filter can take as its state, or variables no filter models."""


@dataclass(frozen=True)
class ModelRoles:
    """The variables the filters use: the hidden state (with a transition), its observation, inputs,
    and the action (a parent of the state's new slice: ``a[t] -> x[t+1]``), if any."""

    state: str
    observation: str | None
    inputs: tuple[str, ...]
    input_offset: int  # the input at o[t + offset] belongs to the new slice x[t+1]
    plate: str | None
    action: str | None = None


def model_roles(model: DBN) -> ModelRoles:
    """Identify the state, observation and input variables of a DBN from its roles and edges."""
    if not isinstance(model, DBN):
        raise RoleError(f"a filter needs a DBN template, got {type(model).__name__}")
    vars_ = model.variables
    g = model.unroll(3)

    def var(n: str) -> str:
        return str(g.attributes(n)["variable"])

    def time(n: str) -> int:
        return int(g.attributes(n)["time"])

    states = []
    for v in vars_.values():
        if v.role != "hidden" or not v.timed:
            continue
        nodes = [n for n in g.nodes if var(n) == v.name and time(n) == 1]
        if any(var(p) == v.name and time(p) == 0 for n in nodes for p in g.parents(n)):
            states.append(v.name)
    if len(states) != 1:
        raise RoleError(
            f"{model.name}: the filters need exactly one hidden variable with a transition x[t] -> x[t+1]; "
            f"found {', '.join(states) or 'none'}"
        )
    state = states[0]
    observed = [v.name for v in vars_.values() if v.role == "observed"
                and any(var(p) == state for n in g.nodes if var(n) == v.name for p in g.parents(n))]
    if len(observed) > 1:
        raise RoleError(f"{model.name}: more than one observation of {state}: {', '.join(observed)}")
    inputs = tuple(v.name for v in vars_.values() if v.role == "input")
    actions = [v.name for v in vars_.values() if v.role == "action"]
    if len(actions) > 1:
        raise RoleError(f"{model.name}: more than one action: {', '.join(actions)}")
    action = actions[0] if actions else None
    if action is not None:
        new = [n for n in g.nodes if var(n) == state and time(n) == 2]
        if not any(var(p) == action and time(p) == 1 for n in new for p in g.parents(n)):
            raise RoleError(f"{model.name}: the action {action} must modulate the transition: add "
                            f"'{action}[t] -> {state}[t+1]'")
    extra = tuple(v for v in vars_ if v not in {state, *observed, *inputs, *actions})
    if extra:
        raise RoleError(
            f"{model.name}: variable {', '.join(extra)} is neither the state {state}, its observation, an "
            f"input nor an action; the filters do not model it"
        )
    offset = 0
    if inputs:
        # the slice of the input node that touches the state at slice 2 (the new slice of the step 1 -> 2)
        o = inputs[0]
        touching = sorted({time(n) for n in g.nodes if var(n) == o
                           for m in (*g.parents(n), *g.children(n)) if var(m) == state and time(m) == 2})
        offset = (touching[0] - 1) if touching else 0
    return ModelRoles(state, observed[0] if observed else None, inputs, offset, vars_[state].plate, action)


def _ref(var: str, dt: int, plate: str | None, dm: int | None) -> str:
    time = "t" if dt == 0 else f"t{dt:+d}"
    if plate is None:
        return f"{var}[{time}]"
    member = plate if not dm else f"{plate}{dm:+d}"
    return f"{var}[{time},{member}]"


def families(model: DBN) -> dict[str, str]:
    """The family of each timed variable with parents, as text to attach a density to (written
    with the child at ``t`` unless the child is the state's new slice, ``x[t+1]``): read off the
    graph at a slice and member away from the edges. Variables whose parents differ from member
    to member (e.g. objects touching given links) are left out."""
    lag = model._backward_lag() + 1
    t = lag + 1
    g = model.unroll(t + lag + 2)
    out: dict[str, str] = {}
    plates = model.plates
    for v in model.variables.values():
        if not v.timed:
            continue
        m = None if v.plate is None else (plates[v.plate] + 1) // 2
        node = model.node_name(v.name, t, m)
        parents = g.parents(node)
        if not parents:
            continue
        refs = []
        uniform = True
        for p in sorted(parents, key=lambda n: (-int(g.attributes(n)["time"]), n)):  # newest first
            a = g.attributes(p)
            pplate = a["plate"]
            if pplate is not None and pplate != v.plate:
                uniform = False
                break
            dm = None if pplate is None else int(a["member"]) - (m or 0)
            refs.append(_ref(str(a["variable"]), int(a["time"]) - t, pplate, dm))
        if not uniform:
            continue
        # written one slice later when a parent is older than the child: x[t+1] | x[t], not x[t] | x[t-1]
        shift = 1 if min(int(g.attributes(p)["time"]) for p in parents) < t else 0
        child = _ref(v.name, shift, v.plate, 0)
        if shift:
            refs = [_shift(r) for r in refs]
        out[v.name] = f"{child} | {', '.join(refs)}"
    return out


def _shift(ref: str) -> str:
    """``x[t-1,l]`` -> ``x[t,l]``, ``x[t]`` -> ``x[t+1]`` (one slice later)."""
    name, _, rest = ref.partition("[")
    time, _, member = rest.rstrip("]").partition(",")
    k = 0 if time == "t" else int(time[1:])
    k += 1
    time = "t" if k == 0 else f"t{k:+d}"
    return f"{name}[{time}{',' + member if member else ''}]"


def state_lines(model: DBN, state: str) -> tuple[str, ...]:
    """The edge templates that are lines between members of ``state`` within a slice."""
    return tuple(e for e in model.edges if "--" in e and all(side.strip().startswith(f"{state}[") for side in e.split("--")))
