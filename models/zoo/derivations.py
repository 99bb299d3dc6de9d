"""Every Markov property the thesis's derivations invoke, checked on the models it names.

Each :class:`DerivationClaim` carries the equation it supports, the claim in the thesis's
notation (neighbours ``A(i)`` of link ``l`` written ``l-1, l+1``; members outside the plate
drop out), and the models on which the thesis says it can be read off. :func:`verify`
checks each claim on each of those models in both readings (see :mod:`models.zoo.thesis`)
and returns the rows of the verification table that ``pgm-snake verify`` prints and
``docs/derivations.md`` records.

>>> rows = verify(keys=["cenbc"])
>>> [(r.equation, r.reading, r.holds) for r in rows if r.equation == "(3.2a)"]
[('(3.2a)', 'figure', True), ('(3.2a)', 'derivation', True)]
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from models.claims import ClaimResult
from models.transforms import DecompositionCoverage, coverage
from models.zoo.thesis import READINGS, THESIS_MODELS, Reading, thesis_model

__all__ = ["DerivationClaim", "DERIVATION_CLAIMS", "DerivationRow", "verify", "decompositions", "to_markdown", "to_text"]

TIMES = range(1, 7)
LATE_TIMES = range(3, 7)  # (6.6) and (7.6) start at t >= 3


@dataclass(frozen=True)
class DerivationClaim:
    equation: str
    claim: str
    models: tuple[str, ...]
    note: str = ""
    times: range = TIMES


# A(i) of link l: the neighbours l-1 and l+1 (dropped at the ends of the body).
_Q_NB = "q[{r},l-1], q[{r},l+1]"


def _qa(r: str) -> str:
    return f"q[{r},l], " + _Q_NB.format(r=r)


DERIVATION_CLAIMS: tuple[DerivationClaim, ...] = (
    # --- Chapter 1: the two general assumptions of Section 1.3.1
    DerivationClaim("Sec. 1.3.1", "p(x[t+1] | x[0:t]) = p(x[t+1] | x[t])", ("generic",), "first-order Markov dynamics"),
    DerivationClaim("Sec. 1.3.1", "p(q[t] | x[0:t]) = p(q[t] | x[t])", ("generic",), "observations depend on their own state"),
    # --- Chapter 3: CenBC
    DerivationClaim("(3.2a)", "p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) = p(O[t] | X[t+1], X[t])", ("cenbc",), "used in (3.4)"),
    DerivationClaim("(3.2b)", "p(Q[t] | O[0:t-1], X[0:t+1], Q[1:t-1]) = p(Q[t] | X[t])", ("cenbc",), "used in (3.6)"),
    DerivationClaim("(3.2c)", "p(X[t+1] | O[0:t-1], X[0:t]) = p(X[t+1] | X[t])", ("cenbc",), "used in (3.7)"),
    DerivationClaim(
        "(3.10)", "p(O[t], X[t+1] | O[0:t-1], X[0:t], Q[1:t]) = p(O[t], X[t+1] | X[t])", ("cenbc",),
        "importance density factorization, read off Fig. 3.1",
    ),
    DerivationClaim(
        "(3.10)", "p(O[0:t-1], X[0:t] | Q[1:t]) = p(O[0:t-1], X[0:t] | Q[1:t-1])", ("cenbc",),
        "a choice of proposal, not a property of the model: Q[t] depends on X[t]",
    ),
    # --- Chapter 4: DecBC
    DerivationClaim("(4.1a)", "p(O[t+1] | O[0:t], X[0:t+1], Q[1:t]) = p(O[t+1] | X[t+1], X[t])", ("decbc-full", "decbc-clustered"), "used in (4.3)"),
    DerivationClaim("(4.1b)", "p(Q[t] | O[0:t], X[0:t+1], Q[1:t-1]) = p(Q[t] | X[t])", ("decbc-full", "decbc-clustered"), "used in (4.4)"),
    DerivationClaim("(4.1c)", "p(X[t+1] | O[0:t], X[0:t]) = p(X[t+1] | X[t])", ("decbc-full", "decbc-clustered"), "used in (4.5)"),
    DerivationClaim("(4.9)", "O[t+1] _||_ O[0:t] | X[t+1], X[t]", ("decbc-full", "decbc-clustered"), "separates the integral"),
    DerivationClaim(
        "(4.11)",
        "p(o[t+1,1], o[t+1,2], o[t+1,3:5] | x[t+1], x[t]) = "
        "p(o[t+1,1] | x[t+1], x[t]) p(o[t+1,2] | x[t+1], x[t]) p(o[t+1,3:5] | x[t+1], x[t])",
        ("decbc-full",), "object groups K1={1}, K2={2}, K3={3,4,5} independent given the states",
    ),
    DerivationClaim(
        "(4.12)", "p(o[t+1,1] | x[t+1], x[t]) = p(o[t+1,1] | x[t+1,1], x[t,1])", ("decbc-full",),
        "a group depends only on the links it touches, L(K1)={1}",
    ),
    DerivationClaim(
        "(4.12)", "p(o[t+1,2] | x[t+1], x[t]) = p(o[t+1,2] | x[t+1,3], x[t,3])", ("decbc-full",),
        "a group depends only on the links it touches, L(K2)={3}",
    ),
    DerivationClaim(
        "(4.12)", "p(o[t+1,3:5] | x[t+1], x[t]) = p(o[t+1,3:5] | x[t+1,4:6], x[t,4:6])", ("decbc-full",),
        "a group depends only on the links it touches, L(K3)={4,5,6}",
    ),
    DerivationClaim(
        "(4.15) premise", "x[t+1,5] _||_ x[t+1,1:3] | x[t+1,4], x[t]", ("decbc-full",),
        "used, not stated: the links' states form a Markov chain along the body (at link 4; the others alike)",
    ),
    DerivationClaim(
        "(4.15)", "v[t,3] _||_ v[t,1] | v[t,2]", ("decbc-stimulus",),
        "the link constraint p(v^(l+1) | v^l): the increments a Markov chain without the object",
    ),
    DerivationClaim(
        "(4.15)", "v[t,3] _||_ v[t,1] | v[t,2], o[t]", ("decbc-stimulus",),
        "the stimulus propagation p(v^(l+1) | v^l, o): a Markov chain given the object",
    ),
    DerivationClaim(
        "(4.12)", "p(O3[t+1] | XL1[t:t+1], XL2[t:t+1], XL3[t:t+1], x[t:t+1]) = p(O3[t+1] | XL3[t:t+1])",
        ("decbc-decoupled",), "the same on the decoupled model",
    ),
    DerivationClaim("(4.17)", "p(X[t+1] | X[0:t], Q[1:t]) = p(X[t+1] | X[t])", ("decbc-full", "decbc-clustered"), "importance density"),
    DerivationClaim(
        "(4.17)", "p(X[0:t] | Q[1:t]) = p(X[0:t] | Q[1:t-1])", ("decbc-full", "decbc-clustered"),
        "a choice of proposal, not a property of the model",
    ),
    DerivationClaim("(4.24)", "p(q[t,l] | x[t], q[t,1:l-1]) = p(q[t,l] | x[t,l])", ("decbc-full",), "p(Q|X) = prod_l p(q^l|x^l) by the chain rule"),
    # --- Chapter 5: DisBC (link l, neighbours l-1 and l+1)
    DerivationClaim(
        "(5.2)", f"p(o[t,l] | o[0:t-1,l], x[0:t+1,l], {_qa('1:t')}) = p(o[t,l] | x[t+1,l], x[t,l])",
        ("disbc-full", "disbc-link"),
    ),
    DerivationClaim(
        "(5.3)", f"p({_qa('t')} | o[0:t-1,l], x[0:t+1,l], {_qa('1:t-1')}) = p({_qa('t')} | x[t,l])",
        ("disbc-full", "disbc-link"),
    ),
    DerivationClaim(
        "(5.5)", f"p(x[t+1,l] | o[0:t-1,l], x[0:t,l], {_qa('1:t-1')}) = p(x[t+1,l] | x[t,l])",
        ("disbc-full", "disbc-link"),
    ),
    DerivationClaim(
        "(5.6)-(5.7)", "p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) = p(q[t,l] | x[t,l]) p(q[t,l-1] | x[t,l]) p(q[t,l+1] | x[t,l])",
        ("disbc-full", "disbc-link"), "observations independent given the link's own state",
    ),
    DerivationClaim("(5.9)", "p(q[t,l-1] | x[t,l], x[t,l-1]) = p(q[t,l-1] | x[t,l-1])", ("disbc-full", "disbc-link")),
    DerivationClaim("(5.9)", "p(q[t,l+1] | x[t,l], x[t,l+1]) = p(q[t,l+1] | x[t,l+1])", ("disbc-full", "disbc-link")),
    DerivationClaim(
        "(5.13)", f"o[t,l] _||_ o[0:t-1,l] | x[0:t+1,l], {_qa('1:t')}", ("disbc-full", "disbc-link"),
        "separates the integral over o",
    ),
    DerivationClaim(
        "(5.15)", f"p(x[t+1,l] | x[0:t,l], {_qa('1:t')}) = p(x[t+1,l] | x[t,l])", ("disbc-full", "disbc-link"),
        "importance density",
    ),
    DerivationClaim(
        "(5.15)", f"p(x[0:t,l] | {_qa('1:t')}) = p(x[0:t,l] | {_qa('1:t-1')})", ("disbc-full", "disbc-link"),
        "a choice of proposal, not a property of the model",
    ),
    # --- Chapter 6: CCRL
    DerivationClaim(
        "(6.3)", "p(x[t], q[t-1], a[t-1], o[t-1] | x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) = p(x[t], q[t-1], a[t-1], o[t-1] | x[t-1])",
        ("ccrl-full", "ccrl-coach"), times=LATE_TIMES,
    ),
    DerivationClaim(
        "(6.4)", "p(x[t], q[t-1], a[t-1], o[t-1] | x[t-1]) = p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1])",
        ("ccrl-full", "ccrl-coach"), times=LATE_TIMES,
    ),
    # --- Chapter 7: DCRL (q^{i,A(i)} = q^i and the neighbours' q)
    DerivationClaim(
        "(7.3)",
        f"p(x[t,l], {_qa('t-1')}, a[t-1,l], o[t-1,l] | x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], {_qa('1:t-2')}) = "
        f"p(x[t,l], {_qa('t-1')}, a[t-1,l], o[t-1,l] | x[t-1,l])",
        ("dcrl-full", "dcrl-link", "dcrl-lcm"), times=LATE_TIMES,
    ),
    DerivationClaim(
        "(7.4)",
        f"p(x[t,l], {_qa('t-1')}, a[t-1,l], o[t-1,l] | x[t-1,l]) = "
        f"p({_qa('t-1')} | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l])",
        ("dcrl-full", "dcrl-link", "dcrl-lcm"), times=LATE_TIMES,
        note="a correction: the printed (7.4) writes p(q[t-1]^{i,A(i)} | x[t-1]^i) twice; checked with it once",
    ),
    DerivationClaim(
        "(7.7)", "p(q[t,l-1], q[t,l+1] | x[t,l]) = p(q[t,l-1] | x[t,l]) p(q[t,l+1] | x[t,l])",
        ("dcrl-full", "dcrl-link", "dcrl-lcm"),
    ),
    DerivationClaim("(7.9)", "p(q[t,l-1] | x[t,l], x[t,l-1]) = p(q[t,l-1] | x[t,l-1])", ("dcrl-full", "dcrl-link", "dcrl-lcm")),
    DerivationClaim("(7.9)", "p(q[t,l+1] | x[t,l], x[t,l+1]) = p(q[t,l+1] | x[t,l+1])", ("dcrl-full", "dcrl-link", "dcrl-lcm")),
)


@dataclass(frozen=True)
class DerivationRow:
    """One line of the verification table."""

    equation: str
    claim: str
    model: str
    figure: str
    reading: Reading
    result: ClaimResult
    note: str = ""

    @property
    def holds(self) -> bool:
        return self.result.holds

    @property
    def fails_at(self) -> str:
        return "" if self.holds else self.result.describe_bindings(self.result.failing)

    @property
    def witness(self) -> str:
        w = self.result.witness
        return "" if w is None else str(w)


def verify(
    keys: Iterable[str] | None = None,
    readings: Sequence[Reading] = READINGS,
    claims: Sequence[DerivationClaim] = DERIVATION_CLAIMS,
) -> list[DerivationRow]:
    """Check every derivation claim on its models (optionally only ``keys``) in each reading."""
    wanted = set(keys) if keys is not None else None
    if wanted is not None:
        unknown = wanted - set(THESIS_MODELS)
        if unknown:
            raise KeyError(f"unknown thesis model {', '.join(sorted(unknown))}; known: {', '.join(THESIS_MODELS)}")
    built: dict[tuple[str, str], object] = {}
    rows = []
    for c in claims:
        for key in c.models:
            if wanted is not None and key not in wanted:
                continue
            for reading in readings:
                model = built.get((key, reading))
                if model is None:
                    model = built[(key, reading)] = thesis_model(key, reading)
                result = model.check(c.claim, times=c.times)  # type: ignore[attr-defined]
                rows.append(DerivationRow(c.equation, c.claim, key, THESIS_MODELS[key].figure, reading, result, c.note))
    return rows


@dataclass(frozen=True)
class DecompositionRow:
    claim: str
    reading: Reading
    coverage: DecompositionCoverage = field(repr=False)


def decompositions(T: int = 3) -> list[DecompositionRow]:
    """The thesis's claims that a graphical decomposition keeps every node and edge."""
    rows = []
    for reading in READINGS:
        disbc = thesis_model("disbc-full", reading)
        link = thesis_model("disbc-link", reading)
        L = disbc.plates["l"]
        rows.append(DecompositionRow(
            "Fig. 5.2: the per-link models keep every node and edge of Fig. 5.1",
            reading, coverage(disbc.unroll(T), [link.unroll(T, l=i) for i in range(1, L + 1)]),
        ))
        rows.append(DecompositionRow(
            "Fig. 6.2: coach and agent models keep every node and edge of Fig. 6.1",
            reading, coverage(thesis_model("ccrl-full", reading).unroll(T),
                              [thesis_model(k, reading).unroll(T) for k in ("ccrl-coach", "ccrl-agent")]),
        ))
        dcrl = thesis_model("dcrl-full", reading)
        rows.append(DecompositionRow(
            "Fig. 7.2: the per-link models keep every node and edge of Fig. 7.2a",
            reading, coverage(dcrl.unroll(T), [thesis_model("dcrl-link", reading).unroll(T, l=i) for i in range(1, L + 1)]),
        ))
        for i in range(1, L + 1):
            rows.append(DecompositionRow(
                f"Fig. 7.4: LCM and LAM keep every node and edge of link {i}'s model (Fig. 7.3)",
                reading, coverage(thesis_model("dcrl-link", reading).unroll(T, l=i),
                                  [thesis_model(k, reading).unroll(T, l=i) for k in ("dcrl-lcm", "dcrl-lam")]),
            ))
    return rows


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


#: models the zoo checks beyond the ones the thesis cites for its claims: the full chain graphs of
#: Chapters 5-7 (the thesis derives on the per-link, coach and agent models)
BEYOND_THE_THESIS = frozenset({"disbc-full", "ccrl-full", "dcrl-full"})


def to_markdown(rows: Sequence[DerivationRow], decomposition_rows: Sequence[DecompositionRow] = (),
                chains: Sequence = ()) -> str:
    """The verification table as Markdown; ``chains`` (:func:`models.zoo.chains.check_chains`) adds
    the derivation chains checked step by step."""
    n_fail = sum(not r.holds for r in rows)
    lines = [
        "# The thesis's Markov properties, verified",
        "",
        "Generated by `pgm-snake verify --markdown docs/derivations.md`; a test keeps this file",
        "in step with the code. Each claim is checked by separation in the moral graph of the",
        "anterior set (chain-graph global Markov property) on an unrolling long enough for it,",
        "for t = 1..6 (t = 3..6 where the thesis starts its recursion at t >= 3) and every link l.",
        "Readings: *figure* draws objects as causes of the states (o -> x); *derivation*",
        "conditions objects on the states (x -> o), as the equations write them. Neighbours",
        "A(i) of link l are l-1 and l+1.",
        "",
        f"{len(rows)} checks, {len(rows) - n_fail} hold, {n_fail} fail.",
        "",
        "The *model* column says whether the thesis cites that model for the claim or the zoo checks",
        "it beyond the thesis (the full chain graphs of DisBC, CCRL and DCRL).",
        "",
        "| equation | claim | model | cited | reading | holds | fails at | witness path | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cited = "beyond the thesis" if r.model in BEYOND_THE_THESIS else "cited"
        lines.append(
            f"| {r.equation} | `{_md_escape(r.claim)}` | {r.model} ({r.figure}) | {cited} | {r.reading} | "
            f"{'yes' if r.holds else '**no**'} | {r.fails_at} | {_md_escape(r.witness)} | {_md_escape(r.note)} |"
        )
    if decomposition_rows:
        lines += ["", "## Decompositions", "", "| claim | reading | result |", "|---|---|---|"]
        for d in decomposition_rows:
            lines.append(f"| {d.claim} | {d.reading} | {_md_escape(str(d.coverage))} |")
    if chains:
        lines += ["", "## Derivation chains, step by step", "",
                  "Each step of the chain checked on random positive distributions of binary variables that",
                  "factorize over the model (numerically, `models.derivation`; only the anterior set of the",
                  "variables a chain names is drawn, which loses nothing), and structurally where the rewrite",
                  "is one the structural method recognises. Densities written `f(...)` are a proposal's: a",
                  "second random distribution that factorizes over the unrolling with the observations cut",
                  "off (a proposal that does not look at them, as the thesis's dynamics proposal). A step",
                  "written `≈` is one the text calls an approximation: it is reported, not counted. In a chain",
                  "as printed, a step after a wrong line fails because it starts from that line; the",
                  "corrected chain shows the right steps. Encoded: chapters 3-7 (`models/zoo/chains.py`).", ""]
        seen: set[tuple[str, str, str]] = set()
        for chain, reading, result in chains:
            lines += [f"### {chain.equations} {chain.title}: {chain.model}, {reading} reading, t = {chain.t}", ""]
            if chain.summary and (chain.equations, chain.model, chain.title) not in seen:
                lines += [chain.summary, ""]
                seen.add((chain.equations, chain.model, chain.title))
            lines += ["| step | equation | verdict | structurally |", "|---|---|---|---|"]
            for s in result.steps:
                where = ", ".join(f"{k}={v}" for k, v in (s.counterexample or {}).items())
                if s.approximate:
                    verdict = "an approximation: an identity after all" if s.holds else f"an approximation, not an identity: differs at {where}"
                else:
                    verdict = "holds" if s.holds else "**fails** at " + where
                lines.append(f"| {s.index + 1} | {_md_escape(s.note)} | {verdict} | "
                             f"{_md_escape(str(s.structural)) if s.structural else 'not a rewrite it recognises'} |")
            lines.append("")
        while lines and lines[-1] == "":
            lines.pop()
    return "\n".join(lines) + "\n"


def to_text(rows: Sequence[DerivationRow], width: int = 60, of: Sequence[DerivationRow] | None = None) -> str:
    """The verification table for a terminal; the closing count is over ``of`` (default ``rows``)."""

    def cut(s: str, n: int) -> str:
        return s if len(s) <= n else s[: n - 1] + "…"

    header = f"{'equation':<12} {'model':<16} {'reading':<10} {'holds':<5}  claim / witness"
    out = [header, "-" * len(header)]
    for r in rows:
        out.append(f"{r.equation:<12} {r.model:<16} {r.reading:<10} {'yes' if r.holds else 'NO':<5}  {cut(r.claim, width)}")
        if not r.holds:
            out.append(f"{'':<47}fails at {r.fails_at}: {r.witness}")
    every = rows if of is None else of
    n_fail = sum(not r.holds for r in every)
    out.append(f"\n{len(every)} checks, {len(every) - n_fail} hold, {n_fail} fail.")
    return "\n".join(out)
