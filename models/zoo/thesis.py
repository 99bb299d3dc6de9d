"""The dissertation's graphical models, declared as DBN templates.

Every model comes in two *readings* where the text and the figures disagree about the
object (input) nodes:

- ``"figure"``: objects are drawn as causes of the states (``o -> x``), as Figs. 1.7, 4.1,
  5.1, 6.2 and 7.2 draw them ("the stimulus is denoted by a directed edge from an
  environmental object to a state", Section 4.1.1);
- ``"derivation"``: objects are conditioned on the states, as the derivations write them
  (``p(O_t | X_{t+1}, X_t)`` in (3.2a), (4.1a), (5.2); ``p(o_{t-1} | x_{t-1})`` in (6.4), (7.4)),
  i.e. the states are the parents of the objects.

Sizes are small (3 links; Section 4.2's example of 6 links and 5 objects for DecBC) so that
every claim can be checked exactly on an unrolling.

>>> m = thesis_model("cenbc", "derivation")
>>> m.unroll(2).parents("O[0]")
('X[0]', 'X[1]')
>>> sorted(THESIS_MODELS)[:3]
['ccrl-agent', 'ccrl-coach', 'ccrl-full']
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from models.dbn import DBN, TemporalModel
from models.errors import ModelSpecError
from models.zoo.snake import attach_snake_densities

__all__ = ["READINGS", "Reading", "ModelSpec", "THESIS_MODELS", "thesis_model", "DECBC_INTERACTIONS"]

Reading = Literal["figure", "derivation"]
READINGS: tuple[Reading, ...] = ("figure", "derivation")

#: Section 4.2's example: K=5 objects in M=3 groups touching links {1}, {3}, {4, 5, 6} of six.
DECBC_INTERACTIONS: dict[int, tuple[int, ...]] = {1: (1,), 2: (3,), 3: (4, 5), 4: (5,), 5: (5, 6)}
#: Objects that touch the same link are coupled by a line (Section 4.1.1).
DECBC_COUPLINGS: tuple[tuple[int, int], ...] = ((3, 4), (4, 5), (3, 5))


@dataclass(frozen=True)
class ModelSpec:
    """A thesis model: its key, the figure it reproduces, and how to build each reading."""

    key: str
    figure: str
    description: str
    build: Callable[[Reading], TemporalModel]

    def __call__(self, reading: Reading = "derivation") -> TemporalModel:
        if reading not in READINGS:
            raise ModelSpecError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}")
        return self.build(reading)


def _generic(reading: Reading) -> DBN:
    dbn = DBN(roles={"q": "observed", "o": "input"}, name="generic controller (Fig. 1.7)")
    dbn.add("x[t] -> x[t+1]", "x[t] -> q[t]")
    # Sec. 1.3.1: "the directed edges between the state and the associated input characterize
    # the likelihood p(o_t | x_{t+1})".
    return dbn.add("o[t] -> x[t+1]" if reading == "figure" else "x[t+1] -> o[t]")


def _cenbc(reading: Reading) -> DBN:
    dbn = DBN(roles={"Q": "observed", "O": "input"}, name="CenBC (Fig. 3.1)")
    dbn.add("X[t] -> X[t+1]", "X[t] -> Q[t]")
    if reading == "figure":
        return dbn.add("O[t] -> X[t+1]")
    # chapter 3's densities: the measurement is the Bhattacharyya one (3.15)
    return attach_snake_densities(dbn.add("X[t] -> O[t]", "X[t+1] -> O[t]"), "bhattacharyya")


def _decbc_full(reading: Reading) -> DBN:
    dbn = DBN(plates={"l": 6, "k": 5}, roles={"q": "observed", "o": "input"}, name="DecBC (Fig. 4.1)")
    dbn.declare("x", plate="l").declare("q", plate="l").declare("o", plate="k")
    dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]")
    dbn.add(*(f"o[t,{a}] -- o[t,{b}]" for a, b in DECBC_COUPLINGS))
    for k, links in DECBC_INTERACTIONS.items():
        for l in links:
            if reading == "figure":
                dbn.add(f"o[t,{k}] -> x[t,{l}]")
            else:
                dbn.add(f"x[t,{l}] -> o[t+1,{k}]", f"x[t+1,{l}] -> o[t+1,{k}]")
    return dbn


def _decbc_clustered(reading: Reading) -> TemporalModel:
    return _decbc_full(reading).cluster({"X": "x[t]", "O": "o[t]", "Q": "q[t]"}, name="DecBC clustered (Fig. 4.2a)")


def _decbc_decoupled(reading: Reading) -> TemporalModel:
    groups = {"O1": "o[t,1]", "O2": "o[t,2]", "O3": "o[t,3:5]", "XL1": "x[t,1]", "XL2": "x[t,3]", "XL3": "x[t,4:6]"}
    return _decbc_full(reading).cluster(groups, name="DecBC decoupled (Fig. 4.3)")


def _decbc_stimulus(reading: Reading) -> DBN:
    """One object group of Fig. 4.3 with the increments v of the three links it touches, coupled
    along the body by lines as the states are in Fig. 4.1; the object stimulates (figure) or is
    conditioned on (derivation) every link of the group, as (4.12)-(4.14) write it."""
    dbn = DBN(plates={"l": 3}, roles={"o": "input"}, name="DecBC stimulus of one object group (Figs. 4.3, 4.5)")
    dbn.declare("v", plate="l").declare("o")
    dbn.add("v[t,l] -- v[t,l+1]")
    return dbn.add("o[t] -> v[t,l]") if reading == "figure" else dbn.add("v[t,l] -> o[t]")


def _disbc_full(reading: Reading) -> DBN:
    dbn = DBN(plates={"l": 3}, roles={"q": "observed", "o": "input"}, name="DisBC (Fig. 5.1)")
    dbn.add("x[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]")
    if reading == "figure":
        return dbn.add("o[t,l] -> x[t+1,l]")
    return attach_snake_densities(dbn.add("x[t,l] -> o[t,l]", "x[t+1,l] -> o[t,l]"), "gaussian")


def _disbc_link(reading: Reading) -> TemporalModel:
    return _disbc_full(reading).decompose(name="DisBC per link (Fig. 5.2)")


def _ccrl_full(reading: Reading) -> DBN:
    roles = {"q": "observed", "o": "input", "s": "observed", "a": "action", "r": "observed"}
    dbn = DBN(roles=roles, name="CCRL (Fig. 6.1)")
    dbn.add("x[t] -> x[t+1]", "x[t] -> q[t]", "a[t] -> x[t+1]")  # coach dynamics, modulated (6.7)
    dbn.add("q[t] -> s[t]", "o[t] -> s[t]", "s[t] -> a[t]", "s[t] -> r[t]", "a[t] -> r[t]")  # agent
    return dbn.add("o[t] -> x[t]" if reading == "figure" else "x[t] -> o[t]")


def _ccrl_coach(reading: Reading) -> TemporalModel:
    return _ccrl_full(reading).restrict(["x", "q", "o", "a"], name="CCRL coach (Fig. 6.2)")


def _ccrl_agent(reading: Reading) -> TemporalModel:
    return _ccrl_full(reading).restrict(["q", "o", "s", "a", "r"], name="CCRL agent (Fig. 6.2)")


def _dcrl_full(reading: Reading) -> DBN:
    roles = {"q": "observed", "o": "input", "s": "observed", "a": "action", "r": "observed"}
    dbn = DBN(plates={"l": 3}, roles=roles, name="DCRL (Figs. 7.2a, 7.3)")
    dbn.add("x[t,l] -> x[t+1,l]", "a[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]")
    dbn.add("q[t,l] -> s[t,l]", "o[t,l] -> s[t,l]", "s[t,l] -> a[t,l]", "s[t,l] -> r[t,l]", "a[t,l] -> r[t,l]")
    # (7.1): the agent state holds the angle phi^{A(i)} to the adjacent links, measured from their observations
    dbn.add("q[t,l-1] -> s[t,l]", "q[t,l+1] -> s[t,l]")
    return dbn.add("o[t,l] -> x[t,l]" if reading == "figure" else "x[t,l] -> o[t,l]")


def _dcrl_link(reading: Reading) -> TemporalModel:
    return _dcrl_full(reading).decompose(name="DCRL per link (Fig. 7.2b)")


def _dcrl_lcm(reading: Reading) -> TemporalModel:
    return _dcrl_link(reading).restrict(["x", "q", "o", "a"], name="DCRL link coach model (Fig. 7.4a)")


def _dcrl_lam(reading: Reading) -> TemporalModel:
    return _dcrl_link(reading).restrict(["q", "o", "s", "a", "r"], name="DCRL link agent model (Fig. 7.4b)")


THESIS_MODELS: dict[str, ModelSpec] = {
    spec.key: spec
    for spec in [
        ModelSpec("generic", "Fig. 1.7", "generic DBN controller: states, observations, inputs", _generic),
        ModelSpec("cenbc", "Fig. 3.1", "centralized controller over the joint state X", _cenbc),
        ModelSpec("decbc-full", "Fig. 4.1", "links and objects (Section 4.2's example: 6 links, 5 objects)", _decbc_full),
        ModelSpec("decbc-clustered", "Fig. 4.2a", "Fig. 4.1 with links, objects and observations clustered", _decbc_clustered),
        ModelSpec("decbc-decoupled", "Fig. 4.3", "object groups and the link groups they touch clustered", _decbc_decoupled),
        ModelSpec("decbc-stimulus", "Figs. 4.3, 4.5", "one object and the increments of the three links of its group", _decbc_stimulus),
        ModelSpec("disbc-full", "Fig. 5.1", "three links with lines between neighbours", _disbc_full),
        ModelSpec("disbc-link", "Fig. 5.2", "the model of one link: own nodes, neighbour states and observations", _disbc_link),
        ModelSpec("ccrl-full", "Fig. 6.1", "coach (x, q, o) and agent (s, a, r) in one POMDP", _ccrl_full),
        ModelSpec("ccrl-coach", "Fig. 6.2", "the coach model (x, q, o, a)", _ccrl_coach),
        ModelSpec("ccrl-agent", "Fig. 6.2", "the agent model (q, o, s, a, r)", _ccrl_agent),
        ModelSpec("dcrl-full", "Figs. 7.2a, 7.3", "three links, each a coach and an agent", _dcrl_full),
        ModelSpec("dcrl-link", "Fig. 7.2b", "the model of one link", _dcrl_link),
        ModelSpec("dcrl-lcm", "Fig. 7.4a", "the link coach model (LCM)", _dcrl_lcm),
        ModelSpec("dcrl-lam", "Fig. 7.4b", "the link agent model (LAM)", _dcrl_lam),
    ]
}


def thesis_model(key: str, reading: Reading = "derivation") -> TemporalModel:
    """Build a thesis model by key (see ``THESIS_MODELS``) in one reading."""
    if key not in THESIS_MODELS:
        raise ModelSpecError(f"unknown thesis model {key!r}; known: {', '.join(THESIS_MODELS)}")
    return THESIS_MODELS[key](reading)
