"""Derivations checked step by step against a model, numerically (issue 17, first part).

A derivation is written one step per line in the notation claims use: products and quotients of
densities ``p(A | B)``, sums ``sum_{x[t]} (...)`` (or integrals ``int ... d x[t]``, the same for
discrete variables), named constants (``k_c``), and from the second line on ``=`` or ``∝``
(``∝_{x[t+1]}``: proportional as a function of the variables named, i.e. the ratio of the two
sides does not depend on them; plain ``∝``: up to one constant). Anything after ``#`` is a note
(the equation number, the property used).

:func:`check_derivation` decides, for each consecutive pair of lines, whether the step is an
identity for the distributions that factorize over the model: it draws random positive
distributions of binary variables that factorize over an unrolling of the model (LWF chain-graph
semantics: ``p = prod over chain components tau of p(tau | pa(tau))``, each a normalised pairwise
Gibbs density over the moral graph of ``tau`` and its parents), evaluates both sides for every
assignment of their free variables, and reports the assignment and the two values where they
differ: a counterexample a reader can check by hand. A step that holds for every draw is
reported as holding numerically.

Beside it, the structural method (:func:`_structural`) recognises the common rewrites and says
what each needs of the graph: identities that need nothing (both sides the same product of joint
probabilities once ``p(H | G) = P(H, G) / P(G)`` and each sum that is a marginal are written out:
the chain rule, Bayes' rule, marginalisation); one density's conditioning set changed
(``p(A | B)`` to ``p(A | C)`` needs ``A`` independent of the difference given the common part,
checked by separation, with the witness path when it fails); under ``∝``, densities dropped
that do not involve the variables named; a density duplicated, dropped once or moved between
numerator and denominator (wrong). Where it recognises the step, the two verdicts must agree
(``StepResult.agree``; hypothesis tests check it on random chain graphs). A sum that needs an
independence (the prediction step ``sum_x p(x' | x) p(x | y)``) has the numeric verdict only.

>>> from models.dbn import DBN
>>> hmm = DBN(roles={"y": "observed"}).add("x[t] -> x[t+1]", "x[t] -> y[t]")
>>> r = check_derivation(hmm, '''
...   p(x[t+1] | y[0:t+1])
...   ∝_{x[t+1]} p(y[t+1] | x[t+1]) p(x[t+1] | y[0:t])               # Bayes' rule
...   = p(y[t+1] | x[t+1]) sum_{x[t]} (p(x[t+1] | x[t]) p(x[t] | y[0:t]))   # the Markov property
... ''', t=1)
>>> r.holds, [s.holds for s in r.steps]
(True, [True, True])
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from models.chain_graph import ChainGraph
from models.claims import resolve
from models.errors import ClaimError, ClaimSyntaxError
from models.notation import Ref, parse_set

__all__ = ["MAX_VARIABLES", "Step", "StepResult", "DerivationResult", "parse_derivation", "check_derivation",
           "random_factorizing_joint"]

#: the largest unrolling checked numerically: 2^24 joint values (128 MiB); a step over 20 binary
#: variables takes about 0.06 s a draw, over 22 about 0.3 s, over 24 about 1.5 s (bench/derivation.py)
MAX_VARIABLES = 24

_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<propto>∝|propto)
  | (?P<sum>sum_|∑_)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<num>[0-9]+(?:\.[0-9]+)?)
  | (?P<punct>[\[\],:+\-()|=*/{}])
""", re.VERBOSE)


# ------------------------------------------------------------------ expressions
@dataclass(frozen=True)
class Expr:
    """A derivation expression: ``kind`` is ``"p"`` (``head``, ``given``), ``"const"`` (``name``),
    ``"num"`` (``value``), ``"prod"`` / ``"div"`` (``args``), ``"sum"`` (``over``, ``args[0]``)."""

    kind: str
    args: tuple[Expr, ...] = ()
    head: tuple[Ref, ...] = ()
    given: tuple[Ref, ...] = ()
    over: tuple[Ref, ...] = ()
    name: str = ""
    value: float = 1.0

    def __str__(self) -> str:
        if self.kind == "p":
            h = ", ".join(map(str, self.head))
            return f"p({h} | {', '.join(map(str, self.given))})" if self.given else f"p({h})"
        if self.kind == "const":
            return self.name
        if self.kind == "num":
            return f"{self.value:g}"
        if self.kind == "prod":
            return " ".join(str(a) for a in self.args)
        if self.kind == "div":
            return f"{self.args[0]} / {self.args[1]}"
        return f"sum_{{{', '.join(map(str, self.over))}}} ({self.args[0]})"


@dataclass(frozen=True)
class Step:
    """One line: its relation to the line before (``"="``, ``"∝"``, or ``""`` for the first), the
    variables a ``∝`` is in, the expression and the note after ``#``."""

    relation: str
    expr: Expr
    text: str
    note: str = ""
    propto_in: tuple[Ref, ...] = ()


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.toks: list[tuple[str, str, int]] = []
        pos = 0
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if m is None:
                raise ClaimSyntaxError(f"unexpected character {text[pos]!r}", text, pos)
            if m.lastgroup != "ws":
                self.toks.append((m.lastgroup or "", m.group(), pos))
            pos = m.end()
        self.toks.append(("end", "", len(text)))
        self.i = 0

    @property
    def tok(self) -> tuple[str, str, int]:
        return self.toks[self.i]

    def fail(self, what: str) -> ClaimSyntaxError:
        kind, value, pos = self.tok
        found = "the end" if kind == "end" else repr(value)
        return ClaimSyntaxError(f"expected {what}, found {found}", self.text, pos)

    def accept(self, value: str) -> bool:
        if self.tok[1] == value and self.tok[0] in ("punct", "propto"):
            self.i += 1
            return True
        return False

    def expect(self, value: str) -> None:
        if not self.accept(value):
            raise self.fail(f"'{value}'")

    def refs_until(self, closer: str) -> tuple[Ref, ...]:
        """References up to the matching ``closer`` (parsed by the claims' notation)."""
        start = self.tok[2]
        depth = 0
        while True:
            kind, value, pos = self.tok
            if kind == "end":
                raise self.fail(f"'{closer}'")
            if value == "[":
                depth += 1
            elif value == "]":
                depth -= 1
            elif depth == 0 and value == closer:
                break
            self.i += 1
        return self._set(self.text[start:self.tok[2]], start)

    def _set(self, chunk: str, offset: int) -> tuple[Ref, ...]:
        try:
            return parse_set(chunk)
        except ClaimSyntaxError as err:
            raise ClaimSyntaxError(err.reason, self.text, offset + err.position) from None

    def density(self) -> Expr:
        self.i += 1  # p
        self.expect("(")
        start = self.tok[2]
        depth, split, end = 0, None, None
        j = self.i
        while True:
            kind, value, pos = self.toks[j]
            if kind == "end":
                raise ClaimSyntaxError("expected ')'", self.text, pos)
            if value in "([":
                depth += 1
            elif value == "]":
                depth -= 1
            elif value == ")":
                if depth == 0:
                    end = pos
                    break
                depth -= 1
            elif value == "|" and depth == 0:
                split = pos
            j += 1
        head_text = self.text[start:split if split is not None else end]
        head = self._set(head_text, start)
        given = self._set(self.text[split + 1:end], split + 1) if split is not None else ()
        self.i = j + 1
        return Expr("p", head=head, given=given)

    def factor(self) -> Expr:
        kind, value, pos = self.tok
        if kind == "name" and value in ("p", "f") and self.toks[self.i + 1][1] == "(":
            return self.density()
        if kind == "sum":
            self.i += 1
            self.expect("{")
            over = self.refs_until("}")
            self.expect("}")
            return Expr("sum", (self.factor(),), over=over)
        if kind == "name" and value == "int":
            self.i += 1
            body = self.product(stop_at_d=True)
            if self.tok[1] != "d":
                raise self.fail("'d' and the variables integrated over")
            self.i += 1
            start = self.tok[2]
            j = self.i
            while True:  # references: a name, its bracket, then ", name[...]" again
                if self.toks[j][0] != "name":
                    break
                j += 1
                if self.toks[j][1] == "[":
                    while self.toks[j][0] != "end" and self.toks[j][1] != "]":
                        j += 1
                    j += 1
                if self.toks[j][1] != ",":
                    break
                j += 1
            end = self.toks[j][2]
            over = self._set(self.text[start:end], start)
            self.i = j
            return Expr("sum", (body,), over=over)
        if value == "(":
            self.i += 1
            inner = self.product()
            self.expect(")")
            return inner
        if kind == "name":
            self.i += 1
            return Expr("const", name=value)
        if kind == "num":
            self.i += 1
            return Expr("num", value=float(value))
        raise self.fail("a density p(A | B), a sum, a constant or '('")

    def product(self, stop_at_d: bool = False) -> Expr:
        args = [self.factor()]
        while True:
            kind, value, _ = self.tok
            if stop_at_d and kind == "name" and value == "d":
                break
            if value == "*":
                self.i += 1
                args.append(self.factor())
            elif value == "/":
                self.i += 1
                num = Expr("prod", tuple(args)) if len(args) > 1 else args[0]
                args = [Expr("div", (num, self.factor()))]
            elif kind in ("name", "sum") or value == "(":
                args.append(self.factor())
            else:
                break
        return args[0] if len(args) == 1 else Expr("prod", tuple(args))

    def line(self, first: bool) -> tuple[str, tuple[Ref, ...], Expr]:
        relation, propto_in = "", ()
        if not first:
            if self.accept("="):
                relation = "="
            elif self.tok[0] == "propto":
                self.i += 1
                relation = "∝"
                if self.tok[1] == "_" or (self.tok[0] == "name" and self.tok[1] == "_"):
                    self.i += 1
                if self.accept("{"):
                    propto_in = self.refs_until("}")
                    self.expect("}")
            else:
                raise self.fail("'=' or '∝' (every line after the first relates to the one before)")
        expr = self.product()
        if self.tok[0] != "end":
            raise self.fail("the end of the step")
        return relation, propto_in, expr


def parse_derivation(text: str | Iterable[str]) -> list[Step]:
    """The steps of a derivation, one per non-empty line (``#`` starts a note); a malformed line
    raises :class:`ClaimSyntaxError` pointing at the character."""
    lines = text.splitlines() if isinstance(text, str) else list(text)
    steps: list[Step] = []
    for raw in lines:
        body, _, note = raw.partition("#")
        body = body.strip()
        if not body:
            continue
        # "∝_{...}" : the tokenizer reads "_" as a name start; split it off for the parser
        body = re.sub(r"^(∝|propto)_\{", r"\1 {", body)
        relation, propto_in, expr = _Parser(body).line(first=not steps)
        steps.append(Step(relation, expr, body, note.strip(), propto_in))
    if len(steps) < 2:
        raise ClaimError("a derivation needs at least two lines: an expression, then '=' or '∝' and the next")
    return steps


# ------------------------------------------------------------------ random distributions
def random_factorizing_joint(g: ChainGraph, rng: np.random.Generator, strength: float = 1.5) -> tuple[list[str], np.ndarray]:
    """A random positive joint of binary variables, one per node of ``g``, that factorizes over
    ``g`` the LWF way: for each chain component ``tau``, ``p(tau | pa(tau))`` is a normalised
    Gibbs density with random unary terms on ``tau`` and random pairwise terms on the edges of the
    moral graph of ``tau`` and its parents that touch ``tau``. Returns (nodes, array ``[2]*n``)."""
    nodes = list(g.nodes)
    n = len(nodes)
    if n > MAX_VARIABLES:
        raise ClaimError(f"the unrolling has {n} binary variables; numeric checking is limited to {MAX_VARIABLES} "
                         f"(2^{MAX_VARIABLES} joint values; this one would need 2^{n} = {2 ** n:,})")
    axis = {v: i for i, v in enumerate(nodes)}
    logp = np.zeros((2,) * n)

    def term(vs: list[str]) -> np.ndarray:
        shape = [1] * n
        for v in vs:
            shape[axis[v]] = 2
        return rng.normal(0.0, strength, size=[2] * len(vs)).reshape(shape)

    for comp in g.chain_components():
        comp = sorted(comp, key=axis.get)
        energy = np.zeros((1,) * n)
        for k, v in enumerate(comp):
            # a full table on each member with its parents (a clique of the moral graph of tau and pa(tau))
            energy = energy + term(sorted({v, *g.parents(v)}, key=axis.get))
            for u in comp[k + 1:]:
                if u in g.neighbours(v):  # a line inside tau
                    energy = energy + term([v, u])
        axes = tuple(axis[v] for v in comp)
        top = energy.max()
        log_z = np.log(np.exp(energy - top).sum(axis=axes, keepdims=True)) + top
        logp = logp + (energy - log_z)
    p = np.exp(logp - logp.max())
    return nodes, p / p.sum()


# ------------------------------------------------------------------ evaluation
class _Factor:
    """A function of some variables as an array with one axis of size 2 per variable (in ``vars`` order)."""

    def __init__(self, vars_: tuple[str, ...], values: np.ndarray):
        self.vars, self.values = vars_, values

    def aligned(self, order: tuple[str, ...]) -> np.ndarray:
        perm = [self.vars.index(v) for v in order if v in self.vars]
        arr = np.transpose(self.values, perm) if perm else self.values
        shape = [2 if v in self.vars else 1 for v in order]
        return arr.reshape(shape)


def _combine(a: _Factor, b: _Factor, op) -> _Factor:
    order = tuple(dict.fromkeys((*a.vars, *b.vars)))
    return _Factor(order, op(a.aligned(order), b.aligned(order)))


@dataclass
class _Evaluator:
    g: ChainGraph
    bindings: Mapping[str, int]
    nodes: list[str]
    joint: np.ndarray
    constants: dict[str, float]
    text: str = ""
    _marginals: dict[tuple[str, ...], np.ndarray] = field(default_factory=dict)

    def nodes_of(self, refs: tuple[Ref, ...]) -> tuple[str, ...]:
        return resolve(self.g, refs, self.bindings, self.text)

    def marginal(self, vars_: tuple[str, ...]) -> np.ndarray:
        key = tuple(sorted(vars_, key=self.nodes.index))
        if key not in self._marginals:
            keep = {self.nodes.index(v) for v in key}
            other = tuple(i for i in range(len(self.nodes)) if i not in keep)
            self._marginals[key] = self.joint.sum(axis=other) if other else self.joint
        return self._marginals[key]

    def __call__(self, e: Expr) -> _Factor:
        if e.kind == "p":
            head, given = self.nodes_of(e.head), self.nodes_of(e.given)
            both = tuple(dict.fromkeys((*head, *given)))
            num = _Factor(tuple(sorted(both, key=self.nodes.index)), self.marginal(both))
            if not given:
                return num
            den = _Factor(tuple(sorted(set(given), key=self.nodes.index)), self.marginal(tuple(set(given))))
            return _combine(num, den, np.divide)
        if e.kind == "const":
            # a named constant: some positive number, the same wherever the name appears
            value = self.constants.setdefault(e.name, float(np.exp(np.random.default_rng(zlib.crc32(e.name.encode())).normal())))
            return _Factor((), np.array(value))
        if e.kind == "num":
            return _Factor((), np.array(e.value))
        if e.kind == "prod":
            out = self(e.args[0])
            for a in e.args[1:]:
                out = _combine(out, self(a), np.multiply)
            return out
        if e.kind == "div":
            return _combine(self(e.args[0]), self(e.args[1]), np.divide)
        inner = self(e.args[0])
        over = set(self.nodes_of(e.over))
        axes = tuple(i for i, v in enumerate(inner.vars) if v in over)
        absent = len(over - set(inner.vars))  # summing over a variable the body does not depend on: x 2 each
        values = inner.values.sum(axis=axes) if axes else inner.values
        return _Factor(tuple(v for v in inner.vars if v not in over), values * 2 ** absent)


@dataclass(frozen=True)
class StepResult:
    """The verdict on one step (from line ``index`` to line ``index + 1``)."""

    index: int
    relation: str
    before: str
    after: str
    note: str
    holds: bool
    counterexample: dict[str, int] | None = None
    values: tuple[float, float] | None = None
    detail: str = ""
    structural: Structural | None = None  # None: a rewrite the structural method does not recognise

    @property
    def agree(self) -> bool | None:
        """Whether the two methods agree (None where the structural one has no verdict)."""
        return None if self.structural is None else self.structural.holds == self.holds

    def __str__(self) -> str:
        head = f"step {self.index + 1} ({self.relation}{', ' + self.note if self.note else ''}): "
        if self.holds:
            text = head + "holds for every distribution drawn"
        else:
            assign = ", ".join(f"{k}={v}" for k, v in (self.counterexample or {}).items())
            vals = f": left {self.values[0]:.6g}, right {self.values[1]:.6g}" if self.values else ""
            text = head + f"fails at {assign or 'the empty assignment'}{vals}{' (' + self.detail + ')' if self.detail else ''}"
        if self.structural is not None:
            text += f"\n      structurally: {self.structural}"
        return text


@dataclass(frozen=True)
class DerivationResult:
    steps: tuple[StepResult, ...]
    bindings: dict[str, int]
    variables: int
    draws: int

    @property
    def holds(self) -> bool:
        return all(s.holds for s in self.steps)

    def __str__(self) -> str:
        where = ", ".join(f"{k} = {v}" for k, v in self.bindings.items())
        lines = [f"{'holds' if self.holds else 'fails'}: {len(self.steps)} steps checked numerically at {where or 'no symbols'} "
                 f"({self.variables} binary variables, {self.draws} random distributions)"]
        return "\n".join([*lines, *(f"  {s}" for s in self.steps)])


@dataclass(frozen=True)
class Structural:
    """The structural verdict on a step: the rewrite recognised, the independences it needs (as
    claims on the unrolled nodes), whether the graph grants them, and the witness of one it does not."""

    rewrite: str
    needs: tuple[str, ...]
    holds: bool
    witness: str = ""

    def __str__(self) -> str:
        needs = "; ".join(self.needs) if self.needs else "nothing"
        verdict = "holds" if self.holds else f"fails{': ' + self.witness if self.witness else ''}"
        return f"{self.rewrite}, needs {needs}: {verdict}"


def _flat(e: Expr, sign: int = 1) -> list[tuple[int, Expr]] | None:
    """A product/quotient of densities and constants as (exponent, term) pairs; None if it holds a sum."""
    if e.kind in ("p", "const", "num"):
        return [(sign, e)]
    if e.kind == "prod":
        out: list[tuple[int, Expr]] = []
        for a in e.args:
            part = _flat(a, sign)
            if part is None:
                return None
            out += part
        return out
    if e.kind == "div":
        num, den = _flat(e.args[0], sign), _flat(e.args[1], -sign)
        return None if num is None or den is None else num + den
    return None


def _has_sum(e: Expr) -> bool:
    return e.kind == "sum" or any(_has_sum(a) for a in e.args)


def _same_terms(fa: list, fb: list, ev: _Evaluator) -> bool:
    def key(item: tuple[int, Expr]) -> tuple:
        sign, e = item
        if e.kind == "p":
            return (sign, tuple(sorted(ev.nodes_of(e.head))), tuple(sorted(ev.nodes_of(e.given))))
        return (sign, e.kind, e.name, e.value)
    return sorted(map(key, fa)) == sorted(map(key, fb))


def _joint_form(e: Expr, ev: _Evaluator) -> dict | None:
    """``e`` as a product of joint probabilities: ``{frozenset of nodes, or a constant: exponent}``
    (zero exponents dropped). A sum is carried out where it is a marginal: the factors that mention
    the summed variables must combine into one joint ``P(S)`` with ``S`` holding them (it becomes
    ``P(S minus them)``); otherwise None (the sum needs an independence: the numeric method judges it)."""
    def add(a: dict, b: dict, sign: int = 1) -> dict:
        out = dict(a)
        for k, v in b.items():
            out[k] = out.get(k, 0) + sign * v
        return {k: v for k, v in out.items() if v}

    if e.kind == "p":
        head, given = set(ev.nodes_of(e.head)), set(ev.nodes_of(e.given))
        out: dict = {frozenset(head | given): 1}
        return add(out, {frozenset(given): 1}, -1) if given else out
    if e.kind == "const":
        return {("const", e.name): 1}
    if e.kind == "num":
        return {} if e.value == 1.0 else {("num", e.value): 1}
    if e.kind in ("prod", "div"):
        parts = [_joint_form(a, ev) for a in e.args]
        if any(part is None for part in parts):
            return None
        if e.kind == "div":
            return add(parts[0], parts[1], -1)  # type: ignore[arg-type]
        total: dict = {}
        for part in parts:
            total = add(total, part)  # type: ignore[arg-type]
        return total
    body = _joint_form(e.args[0], ev)
    if body is None:
        return None
    over = frozenset(ev.nodes_of(e.over))
    touching = {k: v for k, v in body.items() if isinstance(k, frozenset) and k & over}
    if len(touching) != 1:
        return None
    ((joint, power),) = touching.items()
    if power != 1 or not over <= joint:
        return None
    rest = {k: v for k, v in body.items() if k != joint}
    return add(rest, {joint - over: 1}) if joint - over else rest


def _p(k: tuple) -> str:
    return f"p({', '.join(k[2])} | {', '.join(k[3])})" if k[3] else f"p({', '.join(k[2])})"


def _structural(g: ChainGraph, ev: _Evaluator, before: Expr, after: Expr, relation: str,
                propto: tuple[str, ...]) -> Structural | None:
    """The rewrites recognised: terms reordered; one density's conditioning set changed (it needs
    the head independent of the difference given the common part); under ``∝``, factors dropped
    that do not involve the variables named; a density duplicated, dropped once, or moved between
    numerator and denominator (wrong, unless it is identically 1)."""
    # the definition of conditional probability: p(H | G) = P(H, G) / P(G). Both sides as products
    # of joint probabilities (sums carried out where they are marginals); the same on both sides:
    # an identity, whatever the graph (the chain rule, Bayes' rule, marginalisation)
    ja, jb = _joint_form(before, ev), _joint_form(after, ev)
    fa, fb = _flat(before), _flat(after)
    if ja is not None and ja == jb:
        if fa is not None and fb is not None and _same_terms(fa, fb, ev):
            return Structural("the same factors", (), True)
        what = "marginalisation" if _has_sum(before) or _has_sum(after) else "the chain rule / Bayes' rule"
        return Structural(f"{what}: the same joint probabilities on both sides", (), True)
    if fa is None or fb is None:
        return None

    def key(item: tuple[int, Expr]) -> tuple:
        sign, e = item
        if e.kind == "p":
            return (sign, "p", tuple(sorted(ev.nodes_of(e.head))), tuple(sorted(ev.nodes_of(e.given))))
        return (sign, e.kind, e.name, e.value)

    one = lambda k: k[1] == "num" and k[3] == 1.0  # noqa: E731 - a factor 1 changes nothing
    ka, kb = [key(t) for t in fa if not one(key(t))], [key(t) for t in fb if not one(key(t))]
    only_a, only_b = list(ka), list(kb)
    for k in ka:
        if k in only_b:
            only_b.remove(k)
            only_a.remove(k)
    if not only_a and not only_b:
        return Structural("the same factors", (), True)
    if relation == "∝" and not only_b:  # factors dropped: each must be free of the variables it is proportional in
        vary = set(propto) if propto else {v for k in ka if k[1] == "p" for v in (*k[2], *k[3])}
        bad = [k for k in only_a if k[1] == "p" and vary & {*k[2], *k[3]}]
        what = "; ".join(f"{_p(k)} free of {', '.join(sorted(vary))}" for k in only_a if k[1] == "p")
        return Structural("factors dropped under ∝", (what,) if what else (), not bad,
                          "" if not bad else f"{_p(bad[0])} depends on them")
    if relation == "=" and not only_a and len(only_b) == 1 and only_b[0] in ka and only_b[0][1] == "p" \
            and not set(only_b[0][2]) <= set(only_b[0][3]):
        return Structural(f"{_p(only_b[0])} duplicated", (), False, "a density that is not identically 1 appears once more")
    if relation == "=" and not only_b and len(only_a) == 1 and only_a[0] in kb and only_a[0][1] == "p":
        return Structural(f"{_p(only_a[0])} dropped once", (), False, "a density that is not identically 1 appears once less")
    if len(only_a) == 1 and len(only_b) == 1 and only_a[0][1:] == only_b[0][1:] and only_a[0][0] != only_b[0][0] \
            and only_a[0][1] == "p" and not set(only_a[0][2]) <= set(only_a[0][3]):
        return Structural(f"{_p(only_a[0])} moved between numerator and denominator", (), False,
                          "the two sides then differ by its square")
    if len(only_a) == 1 and len(only_b) == 1 and only_a[0][1] == only_b[0][1] == "p" and only_a[0][0] == only_b[0][0] \
            and only_a[0][2] == only_b[0][2]:
        head, b, c = only_a[0][2], set(only_a[0][3]), set(only_b[0][3])
        common = sorted(b & c)
        needs, holds, witness = [], True, ""
        for extra in (sorted(b - c), sorted(c - b)):
            if not extra:
                continue
            claim = f"{', '.join(head)} _||_ {', '.join(extra)} | {', '.join(common)}" if common else f"{', '.join(head)} _||_ {', '.join(extra)}"
            needs.append(claim)
            if not g.separated(list(head), extra, common):
                holds = False
                w = g.witness(list(head), extra, common)
                witness = witness or f"{claim} fails: {w}"
        return Structural(f"p({', '.join(head)} | ...) conditioned on {', '.join(sorted(c)) or 'nothing'} instead of "
                          f"{', '.join(sorted(b)) or 'nothing'}", tuple(needs), holds, witness)
    return None


def _compare(relation: str, left: _Factor, right: _Factor, propto_in: tuple[str, ...], rtol: float
             ) -> tuple[bool, dict[str, int] | None, tuple[float, float] | None, str]:
    order = tuple(dict.fromkeys((*left.vars, *right.vars)))
    a, b = np.broadcast_arrays(left.aligned(order), right.aligned(order))
    if relation == "=":
        bad = ~np.isclose(a, b, rtol=rtol, atol=1e-12)
        if not bad.any():
            return True, None, None, ""
        idx = np.unravel_index(np.argmax(np.abs(a - b) * bad), a.shape)
        return False, {v: int(i) for v, i in zip(order, idx, strict=True)}, (float(a[idx]), float(b[idx])), ""
    ratio = a / b
    vary = tuple(i for i, v in enumerate(order) if not propto_in or v in propto_in)
    ref = ratio.mean(axis=vary, keepdims=True) if vary else ratio
    bad = ~np.isclose(ratio, ref, rtol=rtol, atol=0.0)
    if not bad.any():
        return True, None, None, ""
    idx = np.unravel_index(np.argmax(np.abs(ratio / ref - 1) * bad), ratio.shape)
    return False, {v: int(i) for v, i in zip(order, idx, strict=True)}, (float(a[idx]), float(b[idx])), \
        f"the ratio left / right is {float(ratio[idx]):.6g} here but not the same for every value of " + \
        (", ".join(v for v in order if not propto_in or v in propto_in) or "the variables")


def check_derivation(model: Any, steps: str | Iterable[str] | list[Step], draws: int = 3, seed: int = 0, rtol: float = 1e-7,
                     **bindings: int) -> DerivationResult:
    """Check every step of ``steps`` on ``model`` (a DBN, a view, or a :class:`ChainGraph`) at the
    symbols' ``bindings`` (``t=2``; a DBN defaults ``t`` to 1 and each plate symbol to its second
    member): numerically, on ``draws`` random positive distributions that factorize over the
    unrolling (binary variables, at most :data:`MAX_VARIABLES`). See the module docstring."""
    parsed = steps if isinstance(steps, list) and steps and isinstance(steps[0], Step) else parse_derivation(steps)  # type: ignore[arg-type]
    refs = [r for s in parsed for r in _refs(s.expr)] + [r for s in parsed for r in s.propto_in]
    if isinstance(model, ChainGraph):
        g = model
    else:
        symbols = set().union(*(r.symbols for r in refs)) if refs else set()
        plates = getattr(model, "plates", {})
        for sym in symbols:
            if sym == "t":
                bindings.setdefault("t", 1)
            elif sym in plates:
                bindings.setdefault(sym, min(2, plates[sym]))
        latest = 0
        for r in refs:
            if r.indices:
                item = r.indices[0]
                for e in (item.start, item.stop):
                    if e is not None:
                        latest = max(latest, e.evaluate(dict(bindings)) if (e.symbol is None or e.symbol in bindings) else 0)
        required = model._required() if hasattr(model, "_required") else {}  # a per-link view needs its link
        g = model.unroll(latest + 1, **{k: bindings[k] for k in required if k in bindings})
    rng = np.random.default_rng(seed)
    results = [True] * (len(parsed) - 1)
    out: list[StepResult | None] = [None] * (len(parsed) - 1)
    text = "\n".join(s.text for s in parsed)
    for _ in range(draws):
        nodes, joint = random_factorizing_joint(g, rng)
        ev = _Evaluator(g, dict(bindings), nodes, joint, {}, text)
        values = [ev(s.expr) for s in parsed]
        for i in range(len(parsed) - 1):
            if not results[i]:
                continue
            nxt = parsed[i + 1]
            propto = tuple(ev.nodes_of(nxt.propto_in)) if nxt.propto_in else ()
            ok, cex, vals, detail = _compare(nxt.relation, values[i], values[i + 1], propto, rtol)
            if not ok:
                results[i] = False
                out[i] = StepResult(i, nxt.relation, str(parsed[i].expr), str(nxt.expr), nxt.note, False, cex, vals, detail)
    ev = _Evaluator(g, dict(bindings), list(g.nodes), np.ones((1,)), {}, text)  # names only: the structural method
    for i in range(len(parsed) - 1):
        nxt = parsed[i + 1]
        propto = tuple(ev.nodes_of(nxt.propto_in)) if nxt.propto_in else ()
        structural = _structural(g, ev, parsed[i].expr, nxt.expr, nxt.relation, propto)
        if out[i] is None:
            out[i] = StepResult(i, nxt.relation, str(parsed[i].expr), str(nxt.expr), nxt.note, True, structural=structural)
        else:
            out[i] = replace(out[i], structural=structural)  # type: ignore[arg-type]
    return DerivationResult(tuple(out), dict(bindings), len(g.nodes), draws)  # type: ignore[arg-type]


def _refs(e: Expr) -> list[Ref]:
    out = [*e.head, *e.given, *e.over]
    for a in e.args:
        out += _refs(a)
    return out

