"""Checking conditional-independence claims written the way the thesis writes them.

Three forms are understood (see :mod:`models.notation` for the grammar):

- ``A _||_ B | C`` (also ``⊥``, ``⊥⊥``): ``C`` separates ``A`` from ``B``;
- ``p(A | B) = p(A | C)`` with ``C`` a subset of ``B``: ``A _||_ B minus C | C``;
- ``p(A1, ..., Ak | C) = p(A1 | C) ... p(Ak | C)``: the ``Ai`` are mutually independent
  given ``C`` (checked as ``Ai _||_ A(i+1) ... Ak | C`` for each ``i``).

References resolve against node names such as ``x[3]`` or ``x[3,2]``: ``x[3]`` means every
node whose first index is 3 (the thesis's joint state ``X[t]`` of all links), ranges are
inclusive, and a variable name that matches no node exactly falls back to a unique
case-insensitive match (``X`` for ``x``). A literal index that names no node is an error;
an index computed from a symbol (``t-2`` at ``t = 1``) that falls outside the graph is
dropped, as the thesis's sets are empty before the first slice.

>>> from models.chain_graph import ChainGraph
>>> g = ChainGraph(directed=[("x[0]", "x[1]"), ("x[1]", "x[2]"), ("x[1]", "q[1]")])
>>> r = g.check("p(x[2] | x[0:1], q[1]) = p(x[2] | x[1])")
>>> bool(r), r.tests[0].x, sorted(r.tests[0].y), r.tests[0].z
(True, ('x[2]',), ['q[1]', 'x[0]'], ('x[1]',))
>>> r = g.check("x[2] _||_ x[0]")
>>> bool(r), str(r.witness)
(False, 'x[2] <- x[1] <- x[0]')
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache

from models.chain_graph import ChainGraph
from models.errors import ClaimError, UnknownNodeError
from models.notation import Claim, Ref, parse_claim
from models.separation import Witness, witness

__all__ = ["IndependenceTest", "ClaimInstance", "ClaimResult", "check_claim", "resolve"]

_NODE_NAME = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(-?\d+(?:,-?\d+)*)\])?$")


@dataclass(frozen=True)
class IndependenceTest:
    """One separation query ``x _||_ y | z`` and its outcome."""

    x: tuple[str, ...]
    y: tuple[str, ...]
    z: tuple[str, ...]
    holds: bool
    witness: Witness | None

    def __str__(self) -> str:
        def fmt(s: tuple[str, ...]) -> str:
            return "{" + ", ".join(s) + "}"

        verdict = "holds" if self.holds else f"fails: {self.witness}"
        return f"{fmt(self.x)} _||_ {fmt(self.y)} | {fmt(self.z)}: {verdict}"


@dataclass(frozen=True)
class ClaimInstance:
    """The claim at one binding of its symbols (e.g. ``t = 3``)."""

    bindings: Mapping[str, int]
    tests: tuple[IndependenceTest, ...]

    @property
    def holds(self) -> bool:
        return all(t.holds for t in self.tests)

    @property
    def vacuous(self) -> bool:
        """True when, at this binding, every set on one side is empty (nothing to test)."""
        return not self.tests


@dataclass(frozen=True)
class ClaimResult:
    """The outcome of a claim over all its bindings; truthy when it holds at each of them."""

    claim: Claim
    instances: tuple[ClaimInstance, ...]
    model: str = ""
    notes: tuple[str, ...] = field(default=())

    @property
    def holds(self) -> bool:
        return all(i.holds for i in self.instances)

    def __bool__(self) -> bool:
        return self.holds

    @property
    def failing(self) -> tuple[Mapping[str, int], ...]:
        """The bindings at which the claim fails."""
        return tuple(i.bindings for i in self.instances if not i.holds)

    @property
    def tests(self) -> tuple[IndependenceTest, ...]:
        """Every separation query that was run, in order."""
        return tuple(t for i in self.instances for t in i.tests)

    @property
    def witness(self) -> Witness | None:
        """A connecting path for the first failing query, or None when the claim holds."""
        for t in self.tests:
            if not t.holds:
                return t.witness
        return None

    @property
    def failing_test(self) -> IndependenceTest | None:
        for t in self.tests:
            if not t.holds:
                return t
        return None

    def describe_bindings(self, bindings: Iterable[Mapping[str, int]]) -> str:
        """``t = 1..3, 5`` style summary of a set of bindings."""
        bindings = list(bindings)
        if not bindings:
            return ""
        keys = sorted({k for b in bindings for k in b})
        parts = []
        for k in keys:
            values = sorted({b[k] for b in bindings if k in b})
            parts.append(f"{k} = {_ranges(values)}")
        return ", ".join(parts)

    def __str__(self) -> str:
        where = self.describe_bindings(i.bindings for i in self.instances)
        if self.holds:
            return "holds" + (f" for {where}" if where else "")
        fail_where = self.describe_bindings(self.failing)
        return "fails" + (f" for {fail_where}" if fail_where else "") + f": {self.witness}"


def _ranges(values: list[int]) -> str:
    out: list[str] = []
    i = 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1] == values[j] + 1:
            j += 1
        out.append(str(values[i]) if i == j else f"{values[i]}..{values[j]}")
        i = j + 1
    return ", ".join(out)


# --------------------------------------------------------------------------- resolution
@dataclass(frozen=True)
class _NameIndex:
    by_var: dict[str, list[tuple[tuple[int, ...], str]]]
    by_first: dict[str, dict[int, list[tuple[tuple[int, ...], str]]]]  # variable -> first index (the slice) -> entries
    rank: dict[str, int]  # variable -> the most indices its nodes have
    members: dict[str, tuple[int, int]]  # variable -> (first, last) second index (the plate member), where there is one

    @property
    def variables(self) -> list[str]:
        return list(self.by_var)


def _name_index(g: ChainGraph) -> _NameIndex:
    cached = g.__dict__.get("_claim_name_index")
    if cached is not None:
        return cached
    by_var: dict[str, list[tuple[tuple[int, ...], str]]] = {}
    for n in g.nodes:
        m = _NODE_NAME.match(n)
        if m is None:
            continue
        idx = tuple(int(v) for v in m.group(2).split(",")) if m.group(2) else ()
        by_var.setdefault(m.group(1), []).append((idx, n))
    by_first: dict[str, dict[int, list[tuple[tuple[int, ...], str]]]] = {}
    for var, entries in by_var.items():
        groups = by_first.setdefault(var, {})
        for entry in entries:
            if entry[0]:
                groups.setdefault(entry[0][0], []).append(entry)
    rank = {var: max(len(idx) for idx, _ in entries) for var, entries in by_var.items()}
    members = {}
    for var, entries in by_var.items():
        seconds = [idx[1] for idx, _ in entries if len(idx) >= 2]
        if seconds:
            members[var] = (min(seconds), max(seconds))
    index = _NameIndex(by_var, by_first, rank, members)
    g.__dict__["_claim_name_index"] = index
    return index


def _variable(index: _NameIndex, ref: Ref, text: str) -> str:
    if ref.name in index.by_var:
        return ref.name
    folded = [v for v in index.by_var if v.lower() == ref.name.lower()]
    if len(folded) == 1:
        return folded[0]
    close = difflib.get_close_matches(ref.name, index.variables, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    known = ", ".join(index.variables)
    raise UnknownNodeError(
        f"{ref} (at position {ref.pos} of {text!r}): no variable {ref.name!r} in the graph"
        f"{hint} (variables: {known})",
        (str(ref),),
    )


def _check_index_range(g: ChainGraph, var: str, members: tuple[int, int] | None, example: str, ref: Ref,
                       bounds: list[tuple[int, int]], text: str) -> None:
    """Refuse an index that names what cannot exist (rather than let the claim hold vacuously): a
    single time slice before slice 0, and a literal plate member outside the plate (as
    :meth:`DBN.add` refuses it). A symbolic neighbour such as ``l+1`` past the last member names
    no node, as in edge templates."""
    where = f"{ref} (at position {ref.pos} of {text!r})"
    if ref.indices and ref.indices[0].stop is None and bounds[0][0] < 0:
        raise ClaimError(f"{where} names slice {bounds[0][0]}, before the first slice 0; check the claim for larger t")
    if len(ref.indices) >= 2 and ref.indices[1].is_literal and members is not None:
        lo, hi = bounds[1]
        first, last = members
        if lo < first or hi > last:
            plate = g.attributes(example).get("plate")
            name = f"plate {plate!r}" if plate else f"the members of {var}"
            raise ClaimError(f"{where}: {name} has members {first}..{last}")


def resolve(g: ChainGraph, refs: Iterable[Ref], bindings: Mapping[str, int], text: str = "") -> tuple[str, ...]:
    """The graph's nodes that the references name under ``bindings``, in graph order."""
    index = _name_index(g)
    bindings = dict(bindings)
    out: dict[str, None] = {}
    for ref in refs:
        missing = ref.symbols - set(bindings)
        if missing:
            raise ClaimError(
                f"{ref} (at position {ref.pos} of {text!r}) uses the symbol "
                f"{', '.join(sorted(missing))}, which is not bound; give it a value "
                f"(e.g. g.check(claim, {sorted(missing)[0]}=3)) or check the claim on a DBN"
            )
        var = _variable(index, ref, text)
        entries = index.by_var[var]
        bounds = [item.bounds(bindings) for item in ref.indices]
        max_rank = index.rank[var]
        if len(bounds) > max_rank:
            raise ClaimError(
                f"{ref} (at position {ref.pos} of {text!r}) has {len(bounds)} indices; "
                f"the nodes of {var} have at most {max_rank}"
            )
        _check_index_range(g, var, index.members.get(var), entries[0][1], ref, bounds, text)
        if bounds:  # only the entries at the slices named (the index keeps them by their first index)
            lo0, hi0 = bounds[0]
            by_first = index.by_first[var]
            firsts = range(lo0, hi0 + 1) if hi0 - lo0 < len(by_first) else sorted(by_first)
            candidates = [e for f in firsts for e in by_first.get(f, ())]
        else:
            candidates = entries
        hits = [
            n
            for idx, n in candidates
            if len(idx) >= len(bounds) and all(lo <= idx[k] <= hi for k, (lo, hi) in enumerate(bounds))
        ]
        if not hits and all(item.is_literal for item in ref.indices):
            examples = ", ".join(n for _, n in entries[:3])
            raise UnknownNodeError(
                f"{ref} (at position {ref.pos} of {text!r}) names no node of the graph "
                f"(nodes of {var} look like {examples}, ...)",
                (str(ref),),
            )
        for n in hits:
            out[n] = None
    order = _node_rank(g)
    return tuple(sorted(out, key=order.__getitem__))


def _node_rank(g: ChainGraph) -> dict[str, int]:
    cached = g.__dict__.get("_claim_node_rank")
    if cached is None:
        cached = {n: i for i, n in enumerate(g.nodes)}
        g.__dict__["_claim_node_rank"] = cached
    return cached


# --------------------------------------------------------------------------- checking
def _test(g: ChainGraph, x: tuple[str, ...], y: tuple[str, ...], z: tuple[str, ...]) -> IndependenceTest:
    path = witness(g, x, y, z)  # None exactly when z separates x and y (tests check it against separated)
    return IndependenceTest(x, y, z, path is None, path)


def _overlap(a: tuple[str, ...], b: tuple[str, ...]) -> list[str]:
    bs = set(b)
    return [n for n in a if n in bs]


def instance_tests(g: ChainGraph, claim: Claim, bindings: Mapping[str, int]) -> tuple[IndependenceTest, ...]:
    """The separation queries a claim stands for at one binding, run on ``g``."""
    text = claim.text

    def res(refs: tuple[Ref, ...]) -> tuple[str, ...]:
        return resolve(g, refs, bindings, text)

    if claim.kind == "independence":
        x, y, z = res(claim.x), res(claim.y), res(claim.z)
        for (na, a), (nb, b) in (
            (("the left-hand set", x), ("the right-hand set", y)),
            (("the left-hand set", x), ("the conditioning set", z)),
            (("the right-hand set", y), ("the conditioning set", z)),
        ):
            shared = _overlap(a, b)
            if shared:
                raise ClaimError(f"in {text!r}, {na} and {nb} share {', '.join(shared)}")
        return (_test(g, x, y, z),) if x and y else ()

    assert claim.lhs is not None
    head, given = res(claim.lhs.head), res(claim.lhs.given)
    shared = _overlap(head, given)
    if shared:
        raise ClaimError(f"in {text!r}, {', '.join(shared)} stand on both sides of '|' in {claim.lhs}")
    if claim.kind == "equality":
        rhs = claim.rhs[0]
        head2, cond = res(rhs.head), res(rhs.given)
        if set(head2) != set(head):
            raise ClaimError(
                f"in {text!r}, the two sides are densities of different variables: "
                f"{{{', '.join(head)}}} and {{{', '.join(head2)}}}"
            )
        extra = [n for n in cond if n not in set(given)]
        if extra:
            raise ClaimError(
                f"in {text!r}, p(A | B) = p(A | C) needs C inside B; {', '.join(extra)} "
                f"is in C but not in B"
            )
        dropped = tuple(n for n in given if n not in set(cond))
        return (_test(g, head, dropped, cond),) if head and dropped else ()

    # factorization
    parts = []
    for p in claim.rhs:
        h, c = res(p.head), res(p.given)
        if set(c) != set(given):
            raise ClaimError(
                f"in {text!r}, every factor must condition on the same set as the left-hand "
                f"side; {p} conditions on {{{', '.join(c)}}}, not {{{', '.join(given)}}}"
            )
        parts.append(h)
    seen: dict[str, str] = {}
    for p, h in zip(claim.rhs, parts, strict=True):
        for n in h:
            if n in seen:
                raise ClaimError(f"in {text!r}, {n} stands in two factors: {seen[n]} and {p}")
            seen[n] = str(p)
    if set(seen) != set(head):
        missing = [n for n in head if n not in seen] + [n for n in seen if n not in set(head)]
        raise ClaimError(
            f"in {text!r}, the factors' variables must be those of the left-hand side; "
            f"{', '.join(missing)} is on one side only"
        )
    parts = [h for h in parts if h]
    tests = []
    for i in range(len(parts) - 1):
        rest = tuple(n for h in parts[i + 1 :] for n in h)
        tests.append(_test(g, parts[i], rest, given))
    return tuple(tests)


@lru_cache(maxsize=512)
def _parsed(text: str) -> Claim:
    return parse_claim(text)


def as_claim(claim: str | Claim) -> Claim:
    """A parsed claim (parsing is cached)."""
    return claim if isinstance(claim, Claim) else _parsed(claim)


def check_claim(
    g: ChainGraph, claim: str | Claim, bindings: Mapping[str, int] | None = None, model: str = ""
) -> ClaimResult:
    """Check ``claim`` on one graph with its symbols (if any) bound by ``bindings``."""
    parsed = as_claim(claim)
    bindings = dict(bindings or {})
    inst = ClaimInstance(bindings, instance_tests(g, parsed, bindings))
    return ClaimResult(parsed, (inst,), model)
