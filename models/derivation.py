"""Derivations checked step by step against a model, numerically and structurally (issue 17).

A derivation is written one step per line in the notation claims use: products, quotients and
sums (``+``) of densities ``p(A | B)`` of the model and ``f(A | B)`` of a proposal, sums
``sum_{x[t]} (...)`` (or integrals ``int ... d x[t]``, the same for discrete variables), named
constants (``k_c``), and from the second line on ``=``, ``∝`` (``∝_{x[t+1]}``: proportional as a
function of the variables named, i.e. the ratio of the two sides does not depend on them; plain
``∝``: up to one constant) or ``≈`` (an approximation the text states: reported, not counted).
Anything after ``#`` is a note (the equation number, the property used).

:func:`check_derivation` decides, for each consecutive pair of lines, whether the step is an
identity for the distributions that factorize over the model: it draws random positive
distributions of binary variables that factorize over the anterior set of the variables the
derivation names, in an unrolling of the model (LWF chain-graph semantics: ``p = prod over chain
components tau of p(tau | pa(tau))``, each a normalised Gibbs density over the moral graph of
``tau`` and its parents), evaluates both sides for every assignment of their free variables, and
reports the assignment and the two values where they differ: a counterexample a reader can check
by hand. ``f(...)`` terms are taken from a second random distribution, over the unrolling with
the observed nodes cut off unless another ``proposal`` graph is given.

Beside it, the structural method (:func:`_structural`) recognises the common rewrites and says
what each needs of the graph: identities that need nothing (both sides the same product of joint
probabilities once ``p(H | G) = P(H, G) / P(G)`` and each sum that is a marginal are written out:
the chain rule, Bayes' rule, marginalisation); densities conditioned on other sets (``p(A | B)``
to ``p(A | C)`` needs ``A`` independent of each difference given the common part, checked by
separation, with the witness path when it fails); a density split into a product by the chain
rule (or merged), Bayes' rule, each with conditioning changes; a sum that is a marginal under an
independence (the prediction step ``sum_x p(x' | x) p(x | y)``); rewrites inside sums, and sums
rearranged; under ``∝``, factors dropped that are free of the variables named or independent of
them given the rest; a density duplicated, dropped once or moved between numerator and
denominator (wrong). It fails a step only where that is certain, and otherwise leaves it to the
numeric verdict; where it judges, the two must agree (``StepResult.agree``; hypothesis tests
check it on random chain graphs).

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

#: the largest anterior set checked numerically: 2^24 joint values (128 MiB); a step over 20 binary
#: variables takes about 0.06 s a draw, over 22 about 0.3 s, over 24 about 1.5 s (bench/derivation.py)
MAX_VARIABLES = 24

_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<propto>∝|propto)
  | (?P<approx>≈|approx)
  | (?P<sum>sum_|∑_)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<num>[0-9]+(?:\.[0-9]+)?)
  | (?P<punct>[\[\],:+\-()|=*/{}])
""", re.VERBOSE)


# ------------------------------------------------------------------ expressions
@dataclass(frozen=True)
class Expr:
    """A derivation expression: ``kind`` is ``"p"`` (a density: ``name`` ``p`` for the model or
    ``f`` for the proposal, ``head``, ``given``), ``"const"`` (``name``), ``"num"`` (``value``),
    ``"prod"`` / ``"div"`` / ``"add"`` (``args``), ``"sum"`` (``over``, ``args[0]``)."""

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
            return f"{self.name}({h} | {', '.join(map(str, self.given))})" if self.given else f"{self.name}({h})"
        if self.kind == "const":
            return self.name
        if self.kind == "num":
            return f"{self.value:g}"
        if self.kind == "prod":
            return " ".join(str(a) for a in self.args)
        if self.kind == "div":
            return f"{self.args[0]} / {self.args[1]}"
        if self.kind == "add":
            return "(" + " + ".join(map(str, self.args)) + ")"
        return f"sum_{{{', '.join(map(str, self.over))}}} ({self.args[0]})"


@dataclass(frozen=True)
class Step:
    """One line: its relation to the line before (``"="``, ``"∝"``, ``"≈"``, or ``""`` for the first), the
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
        name = self.tok[1]
        self.i += 1  # p or f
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
        return Expr("p", head=head, given=given, name=name)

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
            inner = self.terms()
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

    def terms(self) -> Expr:
        """Products added together: ``a b + c``."""
        args = [self.product()]
        while self.accept("+"):
            args.append(self.product())
        return args[0] if len(args) == 1 else Expr("add", tuple(args))

    def line(self, first: bool) -> tuple[str, tuple[Ref, ...], Expr]:
        relation, propto_in = "", ()
        if not first:
            if self.accept("="):
                relation = "="
            elif self.tok[0] == "approx":
                self.i += 1
                relation = "≈"
            elif self.tok[0] == "propto":
                self.i += 1
                relation = "∝"
                if self.tok[1] == "_" or (self.tok[0] == "name" and self.tok[1] == "_"):
                    self.i += 1
                if self.accept("{"):
                    propto_in = self.refs_until("}")
                    self.expect("}")
            else:
                raise self.fail("'=', '∝' or '≈' (every line after the first relates to the one before)")
        expr = self.terms()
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
        raise ClaimError(f"the variables named and their anterior set are {n} binary variables; numeric checking is limited to {MAX_VARIABLES} "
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
    proposal: np.ndarray | None = None  # the joint the f(...) densities are taken from
    _marginals: dict[tuple[str, tuple[str, ...]], np.ndarray] = field(default_factory=dict)

    def nodes_of(self, refs: tuple[Ref, ...]) -> tuple[str, ...]:
        return resolve(self.g, refs, self.bindings, self.text)

    def marginal(self, vars_: tuple[str, ...], of: str = "p") -> np.ndarray:
        key = (of, tuple(sorted(vars_, key=self.nodes.index)))
        if key not in self._marginals:
            joint = self.joint if of == "p" else self.proposal
            if joint is None:
                raise ClaimError("the derivation uses a proposal density f(...) but no proposal graph was given")
            keep = {self.nodes.index(v) for v in key[1]}
            other = tuple(i for i in range(len(self.nodes)) if i not in keep)
            self._marginals[key] = joint.sum(axis=other) if other else joint
        return self._marginals[key]

    def __call__(self, e: Expr) -> _Factor:
        if e.kind == "p":
            head, given = self.nodes_of(e.head), self.nodes_of(e.given)
            both = tuple(dict.fromkeys((*head, *given)))
            num = _Factor(tuple(sorted(both, key=self.nodes.index)), self.marginal(both, e.name))
            if not given:
                return num
            den = _Factor(tuple(sorted(set(given), key=self.nodes.index)), self.marginal(tuple(set(given)), e.name))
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
        if e.kind == "add":
            out = self(e.args[0])
            for a in e.args[1:]:
                out = _combine(out, self(a), np.add)
            return out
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
    def approximate(self) -> bool:
        """A step written ``≈``: the text says it is an approximation; ``holds`` says whether it is an identity anyway."""
        return self.relation == "≈"

    @property
    def agree(self) -> bool | None:
        """Whether the two methods agree (None where the structural one has no verdict)."""
        return None if self.structural is None else self.structural.holds == self.holds

    def __str__(self) -> str:
        head = f"step {self.index + 1} ({self.relation}{', ' + self.note if self.note else ''}): "
        if self.approximate:
            head += "an approximation, " + ("and an identity after all: " if self.holds else "not an identity: ")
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
        """Every step that claims an identity (``=``, ``∝``) is one; ``≈`` steps are reported, not counted."""
        return all(s.holds or s.approximate for s in self.steps)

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


def _refs_of(nodes: Iterable[str]) -> tuple[Ref, ...]:
    """Unrolled node names back as references."""
    nodes = list(nodes)
    return tuple(parse_set(", ".join(nodes))) if nodes else ()


def _from_terms(terms: list[tuple[int, Expr]]) -> Expr:
    """A product/quotient from (exponent, term) pairs."""
    num = [e for sign, e in terms if sign == 1] or [Expr("num")]
    den = [e for sign, e in terms if sign == -1]
    top = num[0] if len(num) == 1 else Expr("prod", tuple(num))
    if not den:
        return top
    return Expr("div", (top, den[0] if len(den) == 1 else Expr("prod", tuple(den))))


def _has_sum(e: Expr) -> bool:
    return e.kind == "sum" or any(_has_sum(a) for a in e.args)


_DENSITIES = ("p", "f")


def _key(item: tuple[int, Expr], ev: _Evaluator) -> tuple:
    """A term as ``(sign, density name, sorted head, sorted given)`` or ``(sign, kind, name, value)``."""
    sign, e = item
    if e.kind == "p":
        return (sign, e.name, tuple(sorted(ev.nodes_of(e.head))), tuple(sorted(ev.nodes_of(e.given))))
    return (sign, e.kind, e.name, e.value)


def _joint_form(e: Expr, ev: _Evaluator) -> dict | None:
    """``e`` as a product of joint probabilities: ``{(density name, frozenset of nodes), or a
    constant: exponent}`` (zero exponents dropped). A sum is carried out where it is a marginal:
    the factors that mention the summed variables must combine into one joint ``P(S)`` with ``S``
    holding them (it becomes ``P(S minus them)``); otherwise None."""
    def add(a: dict, b: dict, sign: int = 1) -> dict:
        out = dict(a)
        for k, v in b.items():
            out[k] = out.get(k, 0) + sign * v
        return {k: v for k, v in out.items() if v}

    if e.kind == "p":
        head, given = set(ev.nodes_of(e.head)), set(ev.nodes_of(e.given))
        out: dict = {(e.name, frozenset(head | given)): 1}
        return add(out, {(e.name, frozenset(given)): 1}, -1) if given else out
    if e.kind == "const":
        return {("const", e.name): 1}
    if e.kind == "num":
        return {} if e.value == 1.0 else {("num", e.value): 1}
    if e.kind == "add":
        return None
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
    touching = {k: v for k, v in body.items() if k[0] in _DENSITIES and k[1] & over}
    if len(touching) != 1:
        return None
    ((joint, power),) = touching.items()
    if power != 1 or not over <= joint[1]:
        return None
    rest = {k: v for k, v in body.items() if k != joint}
    return add(rest, {(joint[0], joint[1] - over): 1}) if joint[1] - over else rest


def _p(k: tuple) -> str:
    return f"{k[1]}({', '.join(k[2])} | {', '.join(k[3])})" if k[3] else f"{k[1]}({', '.join(k[2])})"


def _conditioning_change(graphs: Mapping[str, ChainGraph], name: str, head: Iterable[str], b: set[str], c: set[str]
                         ) -> tuple[list[str], bool, str]:
    """What ``name(head | b) = name(head | c)`` needs: the head independent of each difference given
    the common part (both are needed and together sufficient for positive distributions), checked
    by separation in the graph of that density; returns (needs, holds, witness of the first failure)."""
    head = sorted(head)
    common = sorted(b & c)
    needs: list[str] = []
    holds, witness = True, ""
    for extra in (sorted(b - c), sorted(c - b)):
        extra = [v for v in extra if v not in head]
        if not extra:
            continue
        claim = f"{', '.join(head)} _||_ {', '.join(extra)} | {', '.join(common)}" if common else f"{', '.join(head)} _||_ {', '.join(extra)}"
        needs.append(claim + (" (in the proposal)" if name == "f" else ""))
        g = graphs[name]
        if not g.separated(head, extra, common):
            holds = False
            witness = witness or f"{claim} fails: {g.witness(head, extra, common)}"
    return needs, holds, witness


def _factorization(graphs: Mapping[str, ChainGraph], whole: list[tuple], parts: list[tuple], droppable=None
                   ) -> tuple[list[str], bool, str, list[str], list[tuple]] | None:
    """Each density in ``whole`` written as a product of densities in ``parts`` (same name and
    side) whose heads partition its head: by the chain rule in some order, ``p(H | G) = prod_i
    p(H_i | H_(i+1..), G)``, and each factor then conditioned as written (a conditioning change;
    one part: the conditioning change alone). The order as written is tried first, then the
    others. A density with no parts is dropped where ``droppable`` allows it. Returns (needs,
    holds, witness, the rewrites in words, the dropped terms), or None if the terms do not pair up."""
    from itertools import permutations

    remaining = list(parts)
    needs_all: list[str] = []
    holds_all, witness_all = True, ""
    rewrites: list[str] = []
    dropped: list[tuple] = []
    for k in whole:
        mine = [m for m in remaining if m[0] == k[0] and m[1] == k[1] and k[1] in _DENSITIES and set(m[2]) <= set(k[2])]
        covered = [v for m in mine for v in m[2]]
        virtual: tuple | None = None
        if mine and len(covered) == len(set(covered)) and set(covered) < set(k[2]) and droppable is not None:
            # under ∝: the rest of the head's density, p(rest | G), is the last factor of the chain rule and is dropped
            rest = tuple(sorted(set(k[2]) - set(covered)))
            virtual = (k[0], k[1], rest, k[3])
            if not droppable(virtual):
                return None
        elif not mine or sorted(covered) != sorted(k[2]):
            if droppable is not None and droppable(k):
                dropped.append(k)
                continue
            return None
        for m in mine:
            remaining.remove(m)
        first = None
        orders = permutations(mine) if len(mine) <= 5 else iter([tuple(mine)])
        if virtual is not None:
            dropped.append(virtual)
            orders = (tuple(o) + (virtual,) for o in orders)
        for order in orders:
            needs: list[str] = []
            holds, witness = True, ""
            for i, m in enumerate(order):
                full = {v for x in order[i + 1:] for v in x[2]} | set(k[3])
                n, h, w = _conditioning_change(graphs, k[1], m[2], full, set(m[3]))
                needs += n
                holds, witness = holds and h, witness or w
            if first is None or (holds and not first[1]):
                first = (needs, holds, witness)
            if holds:
                break
        assert first is not None
        needs_all += first[0]
        holds_all, witness_all = holds_all and first[1], witness_all or first[2]
        if len(mine) == 1 and virtual is None:
            m = mine[0]
            rewrites.append(f"{k[1]}({', '.join(k[2])} | ...) conditioned on {', '.join(m[3]) or 'nothing'} instead of {', '.join(k[3]) or 'nothing'}")
        else:
            rewrites.append(f"{_p(k)} split into {' '.join(_p(m) for m in (*mine, *([virtual] if virtual else [])))} by the chain rule")
    if remaining:
        return None
    return needs_all, holds_all, witness_all, rewrites, dropped


def _as_marginal(graphs: Mapping[str, ChainGraph], ev: _Evaluator, e: Expr) -> tuple[Expr, list[str], bool] | None:
    """A sum of a product of densities (one name) that is a marginal once each density is
    conditioned on what the chain rule needs: ``sum_S prod_i p(H_i | G_i) = p(H minus S | C)`` where,
    in some order, the last density's conditioning set is ``C`` and each other is conditioned on
    the heads after it and ``C`` (the prediction step ``sum_x p(x' | x) p(x | y) = p(x' | y)`` needs
    ``x' _||_ y | x``). Returns (the density, the independences needed, whether they hold)."""
    from itertools import permutations

    terms = _flat(e.args[0])
    if terms is None or any(sign != 1 or t.kind != "p" for sign, t in terms):
        return None
    if len({t.name for _, t in terms}) != 1 or len(terms) < 2 or len(terms) > 5:
        return None
    name = terms[0][1].name
    keys = [_key(t, ev) for t in terms]
    over = set(ev.nodes_of(e.over))
    heads = [set(k[2]) for k in keys]
    if sum(map(len, heads)) != len(set().union(*heads)) or not over <= set().union(*heads):
        return None
    best = None
    for order in permutations(range(len(keys))):
        c = set(keys[order[-1]][3])
        if c & over or c & set().union(*heads):
            continue
        needs, holds = [], True
        for i, j in enumerate(order):
            full = {v for x in order[i + 1:] for v in keys[x][2]} | c
            n, h, _ = _conditioning_change(graphs, name, keys[j][2], full, set(keys[j][3]))
            needs += n
            holds = holds and h
        if best is None or (holds and not best[2]):
            best = (c, needs, holds)
        if holds:
            break
    if best is None:
        return None
    c, needs, holds = best
    left = sorted(set().union(*heads) - over, key=ev.nodes.index)
    if not left:
        return None
    ref = lambda vs: tuple(parse_set(", ".join(vs)))  # noqa: E731 - unrolled node names back as references
    return Expr("p", head=ref(left), given=ref(sorted(c, key=ev.nodes.index)) if c else (), name=name), needs, holds


def _reduce_sums(graphs: Mapping[str, ChainGraph], ev: _Evaluator, e: Expr, needs: list[str]) -> tuple[Expr, bool]:
    """``e`` with each sum that is not a plain marginal replaced by the density it is one of under
    the independences :func:`_as_marginal` finds (appended to ``needs``); False if one fails."""
    if e.kind == "sum" and _joint_form(e, ev) is None:
        got = _as_marginal(graphs, ev, e)
        if got is not None:
            needs += got[1]
            return got[0], got[2]
        return e, True
    if e.kind in ("prod", "div", "add"):
        ok = True
        args = []
        for a in e.args:
            r, h = _reduce_sums(graphs, ev, a, needs)
            args.append(r)
            ok = ok and h
        return replace(e, args=tuple(args)), ok
    return e, True


@dataclass(frozen=True)
class _Item:
    """A factor of a product in normal form: a density or constant (``key`` as :func:`_key`), or a
    sum (``key`` ``("sum", sign, over, inner keys)``) of the factors that mention its variables."""

    key: tuple
    expr: Expr
    free: frozenset


def _normal(e: Expr, ev: _Evaluator, sign: int = 1) -> list[_Item] | None:
    """``e`` as a product of items, each sum holding only the factors that mention its variables
    and split into independent sums where its factors share no summed variable (None for ``+``)."""
    if e.kind in ("p", "const", "num"):
        k = _key((sign, e), ev)
        free = frozenset((*k[2], *k[3])) if e.kind == "p" else frozenset()
        return [] if e.kind == "num" and e.value == 1.0 else [_Item(k, e if sign == 1 else Expr("div", (Expr("num"), e)), free)]
    if e.kind == "prod":
        out: list[_Item] = []
        for a in e.args:
            part = _normal(a, ev, sign)
            if part is None:
                return None
            out += part
        return out
    if e.kind == "div":
        num, den = _normal(e.args[0], ev, sign), _normal(e.args[1], ev, -sign)
        return None if num is None or den is None else num + den
    if e.kind == "add":
        return None
    body = _normal(e.args[0], ev)
    if body is None:
        return None
    over = frozenset(ev.nodes_of(e.over))
    out = [it for it in body if not it.free & over]
    inside = [it for it in body if it.free & over]
    groups: list[list[_Item]] = []
    for it in inside:  # items joined when they share a summed variable
        joined = [g for g in groups if any(it.free & other.free & over for other in g)]
        merged = [it] + [x for g in joined for x in g]
        groups = [g for g in groups if g not in joined] + [merged]
    used: set[str] = set()
    for g in groups:
        s_over = frozenset(v for it in g for v in it.free) & over
        used |= s_over
        g = sorted(g, key=lambda it: repr(it.key))
        ref = tuple(parse_set(", ".join(sorted(s_over, key=ev.nodes.index))))
        body_expr = g[0].expr if len(g) == 1 else Expr("prod", tuple(it.expr for it in g))
        sum_expr = Expr("sum", (body_expr,), over=ref)
        free = frozenset(v for it in g for v in it.free) - s_over
        out.append(_Item(("sum", sign, tuple(sorted(s_over)), tuple(repr(it.key) for it in g)),
                         sum_expr if sign == 1 else Expr("div", (Expr("num"), sum_expr)), free))
    if over - used:  # summing a binary variable nothing depends on: a factor 2 each
        out.append(_Item((sign, "num", "", 2.0 ** len(over - used)), Expr("num", value=2.0 ** (sign * len(over - used))), frozenset()))
    return out


def _sums_pairwise(graphs: Mapping[str, ChainGraph], ev: _Evaluator, before: Expr, after: Expr, relation: str,
                   propto: tuple[str, ...]) -> Structural | None:
    """Both sides the same sums in the same order, with a rewrite inside each (judged where it
    holds pointwise) and outside: the form as written, before :func:`_normal` moves factors."""
    def split(e: Expr) -> tuple[list[Expr], list[Expr]] | None:
        args = e.args if e.kind == "prod" else (e,)
        if any(a.kind in ("div", "add", "prod") for a in args):
            return None
        return [a for a in args if not _has_sum(a)], [a for a in args if _has_sum(a)]

    pa, pb = split(before), split(after)
    if pa is None or pb is None or len(pa[1]) != len(pb[1]) or not pa[1]:
        return None
    pairs = []
    for x, y in zip(pa[1], pb[1], strict=True):
        if str(x) == str(y):
            continue
        if x.kind != "sum" or y.kind != "sum" or set(ev.nodes_of(x.over)) != set(ev.nodes_of(y.over)):
            return None
        pairs.append((x.args[0], y.args[0], tuple(ev.nodes_of(x.over))))
    rest = lambda items: Expr("prod", tuple(items)) if items else Expr("num")  # noqa: E731
    return _inside_and_outside(graphs, ev, pairs, rest(pa[0]), rest(pb[0]), relation, propto)


def _inside_and_outside(graphs: Mapping[str, ChainGraph], ev: _Evaluator, pairs: list[tuple[Expr, Expr, tuple[str, ...]]],
                        rest_a: Expr, rest_b: Expr, relation: str, propto: tuple[str, ...]) -> Structural | None:
    """Sums paired up (their bodies, the variables summed), judged body by body where the rewrite
    holds pointwise (under ∝ also free of the summed variables), and the factors outside them."""
    needs, inner = [], []
    for body_a, body_b, over_vars in pairs:
        inner_propto = tuple(sorted({*propto, *over_vars})) if relation == "∝" and propto else ()
        r = _structural(graphs, ev, body_a, body_b, relation if relation == "∝" else "=", inner_propto)
        if r is None or not r.holds:
            return None
        needs += r.needs
        inner.append(r.rewrite)
    outer = _structural(graphs, ev, rest_a, rest_b, relation, propto)
    if outer is None or not outer.holds:
        return None
    return Structural("inside the sums: " + "; ".join(inner) + ("" if outer.rewrite == "the same factors" else f"; outside: {outer.rewrite}"),
                      (*needs, *outer.needs), True)


def _structural(graphs: Mapping[str, ChainGraph], ev: _Evaluator, before: Expr, after: Expr, relation: str,
                propto: tuple[str, ...]) -> Structural | None:
    """The rewrites recognised: terms reordered; the definition of conditional probability (the
    chain rule, Bayes' rule, marginalisation); one density's conditioning set changed (it needs
    the head independent of the difference given the common part); a density split into a product
    (or products merged) by the chain rule and conditioning changes; a sum replaced by the
    marginal it is under independences (the prediction step); a rewrite inside sums; under ``∝``,
    factors dropped that do not involve the variables named; a density duplicated, dropped once,
    or moved between numerator and denominator (wrong, unless it is identically 1). ``graphs``
    maps a density name (``p``, ``f``) to the graph it factorizes over."""
    if relation == "≈":
        return None
    # the definition of conditional probability: p(H | G) = P(H, G) / P(G). Both sides as products
    # of joint probabilities (sums carried out where they are marginals); the same on both sides:
    # an identity, whatever the graph (the chain rule, Bayes' rule, marginalisation)
    ja, jb = _joint_form(before, ev), _joint_form(after, ev)
    fa, fb = _flat(before), _flat(after)
    if ja is not None and ja == jb:
        if fa is not None and fb is not None and sorted(_key(t, ev) for t in fa) == sorted(_key(t, ev) for t in fb):
            return Structural("the same factors", (), True)
        what = "marginalisation" if _has_sum(before) or _has_sum(after) else "the chain rule / Bayes' rule"
        return Structural(f"{what}: the same joint probabilities on both sides", (), True)
    if (ja is None or jb is None) and (_has_sum(before) or _has_sum(after)):
        needs: list[str] = []
        ra, ha = _reduce_sums(graphs, ev, before, needs)
        rb, hb = _reduce_sums(graphs, ev, after, needs)
        if needs and ha and hb:  # a failing need inside a sum is left to the numeric method
            ja2, jb2 = _joint_form(ra, ev), _joint_form(rb, ev)
            needs = list(dict.fromkeys(needs))
            if ja2 is not None and ja2 == jb2:
                return Structural("a sum that is a marginal under independences", tuple(needs), True)
            rest = _structural(graphs, ev, ra, rb, relation, propto) if not (_has_sum(ra) or _has_sum(rb)) else None
            if rest is not None and rest.holds:
                return Structural(f"sums that are marginals under independences, then {rest.rewrite}", (*needs, *rest.needs), True)
        # both sides in normal form: factors free of the summed variables taken out of the sums,
        # sums of factors that share no summed variable split; the same sums, with a rewrite inside
        # each (judged where it holds pointwise: a sum can hide a difference) and outside
        direct = _sums_pairwise(graphs, ev, before, after, relation, propto)
        if direct is not None:
            return direct
        na, nb = _normal(before, ev), _normal(after, ev)
        if na is None or nb is None:
            return None
        if sorted(repr(it.key) for it in na) == sorted(repr(it.key) for it in nb):
            return Structural("the sums rearranged: factors free of the summed variables taken out, independent sums split", (), True)
        sa = {(it.key[1], it.key[2]): it for it in na if it.key[0] == "sum"}
        sb = {(it.key[1], it.key[2]): it for it in nb if it.key[0] == "sum"}
        if set(sa) != set(sb) or len(sa) != sum(it.key[0] == "sum" for it in na) or len(sb) != sum(it.key[0] == "sum" for it in nb):
            return None
        pairs = []
        for where, x in sa.items():
            y = sb[where]
            if x.key != y.key:
                bx, by = (x.expr if where[0] == 1 else x.expr.args[1]), (y.expr if where[0] == 1 else y.expr.args[1])
                pairs.append((bx.args[0], by.args[0], tuple(where[1])))
        rest = lambda items: Expr("prod", tuple(it.expr for it in items if it.key[0] != "sum")) \
            if any(it.key[0] != "sum" for it in items) else Expr("num")  # noqa: E731
        return _inside_and_outside(graphs, ev, pairs, rest(na), rest(nb), relation, propto)
    if fa is None or fb is None:
        return None

    one = lambda k: k[1] == "num" and k[3] == 1.0  # noqa: E731 - a factor 1 changes nothing
    ka, kb = [_key(t, ev) for t in fa if not one(_key(t, ev))], [_key(t, ev) for t in fb if not one(_key(t, ev))]
    only_a, only_b = list(ka), list(kb)
    for k in ka:
        if k in only_b:
            only_b.remove(k)
            only_a.remove(k)
    if not only_a and not only_b:
        return Structural("the same factors", (), True)
    if relation == "=" and not only_a and len(only_b) == 1 and only_b[0] in ka and only_b[0][1] in _DENSITIES \
            and not set(only_b[0][2]) <= set(only_b[0][3]):
        return Structural(f"{_p(only_b[0])} duplicated", (), False, "a density that is not identically 1 appears once more")
    if relation == "=" and not only_b and len(only_a) == 1 and only_a[0] in kb and only_a[0][1] in _DENSITIES:
        return Structural(f"{_p(only_a[0])} dropped once", (), False, "a density that is not identically 1 appears once less")
    if len(only_a) == 1 and len(only_b) == 1 and only_a[0][1:] == only_b[0][1:] and only_a[0][0] != only_b[0][0] \
            and only_a[0][1] in _DENSITIES and not set(only_a[0][2]) <= set(only_a[0][3]):
        return Structural(f"{_p(only_a[0])} moved between numerator and denominator", (), False,
                          "the two sides then differ by its square")
    vary = set(propto) if propto else {v for k in ka if k[1] in _DENSITIES for v in (*k[2], *k[3])}

    def drop(k: tuple) -> tuple[bool, list[str], bool, str]:
        """Under ∝, may ``k`` go? (a factor free of the variables it is proportional in, or a
        density that depends on them only through its conditioning set and is independent of
        them there: then the needs, whether they hold, the witness)."""
        if relation != "∝":
            return False, [], True, ""
        if k[1] not in _DENSITIES or not vary & {*k[2], *k[3]}:
            return True, [], True, ""
        if vary & set(k[2]):
            return False, [], True, ""
        n, h, w = _conditioning_change(graphs, k[1], k[2], set(k[3]), set(k[3]) - vary)
        return True, [c + " (so it is free of them)" for c in n], h, w

    def droppable(k: tuple) -> bool:
        return drop(k)[0]

    for whole, parts, merged in ((only_a, only_b, False), (only_b, only_a, True)):
        got = _factorization(graphs, whole, parts, droppable if not merged else None)
        if got is None:
            continue
        needs, holds, witness, rewrites, dropped = got
        for k in dropped:
            _, n, h, w = drop(k)
            needs, holds, witness = needs + n, holds and h, witness or w
        bad: list[tuple] = []
        what = rewrites + ([f"dropped under ∝: {', '.join(_p(k) if k[1] in _DENSITIES else str(k[2]) for k in dropped)} "
                            f"(they must be free of {', '.join(sorted(vary))})"] if dropped else [])
        if dropped and not rewrites:
            rewrite = "factors dropped under ∝"
            needs = [f"{_p(k)} free of {', '.join(sorted(vary))}" for k in dropped if k[1] in _DENSITIES] + \
                [n for n in needs if n.endswith("(so it is free of them)")]
        else:
            rewrite = ("read right to left: " if merged else "") + "; ".join(what)
        return Structural(rewrite, tuple(needs), holds and not bad, witness)
    # Bayes' rule or the chain rule, then densities conditioned on less: each new density
    # p(H | G') read as p(H | G) with G the other variables of a replaced term that holds H; if
    # the sides then have the same joint probabilities, the step needs H _||_ G - G' | G' (and back)
    if ja is not None and jb is not None and relation == "=":
        fresh = [k for k in only_b if k[1] in _DENSITIES]
        options = []
        for k in fresh:
            cands = [tuple(sorted(set((*w[2], *w[3])) - set(k[2]))) for w in only_a
                     if w[1] == k[1] and set(k[2]) <= set((*w[2], *w[3]))]
            cands += [w[3] for w in fresh if w is not k and w[1] == k[1] and w[2] == k[2]]  # as another density of the same head
            options.append([c for c in dict.fromkeys(cands) if set(c) != set(k[3])] + [k[3]])
        from itertools import product as cartesian
        if np.prod([len(o) for o in options], dtype=float) > 4096:  # too many readings to try: no verdict
            return None
        choices = sorted(cartesian(*options), key=lambda ch: sum(c != k[3] for k, c in zip(fresh, ch, strict=True)))[:256]
        for choice in choices:
            changed = {k: c for k, c in zip(fresh, choice, strict=True) if c != k[3]}
            if not changed:
                continue
            read = [(kk[0], Expr("p", head=_refs_of(kk[2]), given=_refs_of(changed.get(kk, kk[3])), name=kk[1]))
                    if kk in changed else None for kk in kb]
            terms = [r if r is not None else t for r, t in zip(read, [t for t in fb if not one(_key(t, ev))], strict=True)]
            if _joint_form(_from_terms(terms), ev) != ja:
                continue
            needs, holds, witness = [], True, ""
            for k, c in changed.items():
                n, h, w = _conditioning_change(graphs, k[1], k[2], set(c), set(k[3]))
                needs, holds, witness = needs + n, holds and h, witness or w
            found = Structural("Bayes' rule / the chain rule, then " + "; ".join(
                f"{k[1]}({', '.join(k[2])} | ...) conditioned on {', '.join(k[3]) or 'nothing'} instead of {', '.join(c)}"
                for k, c in changed.items()), tuple(needs), holds, witness)
            if holds:  # a reading whose independences hold is a proof; one whose do not proves nothing (another may hold)
                return found
    if relation == "∝" and not only_b:
        bad = [k for k in only_a if not droppable(k)]
        return Structural("factors dropped under ∝", tuple(f"{_p(k)} free of {', '.join(sorted(vary))}" for k in only_a if k[1] in _DENSITIES),
                          False, f"{_p(bad[0])} depends on them" if bad else "")
    return None


def _ties_first(deviation: np.ndarray) -> np.ndarray:
    """``deviation`` rounded to 9 significant digits, so that the witness of a failed comparison
    (its argmax) is the first of entries that differ only by rounding: the same on every numpy
    build, whose summation order differs in the last bits.

    >>> int(np.argmax(_ties_first(np.array([0.5, 0.5 + 1e-15]))))
    0
    """
    scale = float(deviation.max()) if deviation.size else 0.0
    return np.round(deviation / scale, 9) if scale > 0 else deviation


def _compare(relation: str, left: _Factor, right: _Factor, propto_in: tuple[str, ...], rtol: float
             ) -> tuple[bool, dict[str, int] | None, tuple[float, float] | None, str]:
    order = tuple(dict.fromkeys((*left.vars, *right.vars)))
    a, b = np.broadcast_arrays(left.aligned(order), right.aligned(order))
    if relation in ("=", "≈"):
        bad = ~np.isclose(a, b, rtol=rtol, atol=1e-12)
        if not bad.any():
            return True, None, None, ""
        idx = np.unravel_index(np.argmax(_ties_first(np.abs(a - b) * bad)), a.shape)
        return False, {v: int(i) for v, i in zip(order, idx, strict=True)}, (float(a[idx]), float(b[idx])), ""
    ratio = a / b
    vary = tuple(i for i, v in enumerate(order) if not propto_in or v in propto_in)
    ref = ratio.mean(axis=vary, keepdims=True) if vary else ratio
    bad = ~np.isclose(ratio, ref, rtol=rtol, atol=0.0)
    if not bad.any():
        return True, None, None, ""
    idx = np.unravel_index(np.argmax(_ties_first(np.abs(ratio / ref - 1) * bad)), ratio.shape)
    return False, {v: int(i) for v, i in zip(order, idx, strict=True)}, (float(a[idx]), float(b[idx])), \
        f"the ratio left / right is {float(ratio[idx]):.6g} here but not the same for every value of " + \
        (", ".join(v for v in order if not propto_in or v in propto_in) or "the variables")


def _without_observations(g: ChainGraph) -> ChainGraph:
    """The default proposal graph: ``g`` with every edge into or out of an observed node removed
    (a proposal that does not look at the observations, such as the dynamics)."""
    observed = {n for n in g.nodes if g.attributes(n).get("role") == "observed"}
    return ChainGraph(nodes=list(g.nodes),
                      directed=[(a, b) for a, b in g.directed_edges if a not in observed and b not in observed],
                      undirected=[(a, b) for a, b in g.undirected_edges if a not in observed and b not in observed],
                      attributes={n: g.attributes(n) for n in g.nodes})


def check_derivation(model: Any, steps: str | Iterable[str] | list[Step], draws: int = 3, seed: int = 0, rtol: float = 1e-7,
                     proposal: ChainGraph | None = None, **bindings: int) -> DerivationResult:
    """Check every step of ``steps`` on ``model`` (a DBN, a view, or a :class:`ChainGraph`) at the
    symbols' ``bindings`` (``t=2``; a DBN defaults ``t`` to 1 and each plate symbol to its second
    member): numerically, on ``draws`` random positive distributions that factorize over the
    unrolling (binary variables, at most :data:`MAX_VARIABLES`), and structurally. See the module docstring.

    Only the anterior set of the variables the derivation names is drawn: its marginal factorizes
    over the induced subgraph, and every distribution on that subgraph extends to the whole graph,
    so nothing is lost. Densities written ``f(...)`` are a proposal's: a second random distribution,
    drawn to factorize over ``proposal`` (default: the unrolling with the observed nodes cut off,
    a proposal that does not look at the observations, as the thesis's dynamics proposal)."""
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
    text = "\n".join(s.text for s in parsed)
    named = _Evaluator(g, dict(bindings), list(g.nodes), np.ones((1,)), {}, text)
    mentioned = {v for r in refs for v in named.nodes_of((r,))}
    anterior = g.anterior_set(sorted(mentioned)) if mentioned else set()
    g = g.subgraph([n for n in g.nodes if n in anterior])
    uses_f = any(_names(s.expr) & {"f"} for s in parsed)
    gf = (proposal.subgraph([n for n in g.nodes if n in proposal]) if proposal is not None else _without_observations(g)) if uses_f else None
    if gf is not None and set(gf.nodes) != set(g.nodes):
        raise ClaimError(f"the proposal graph lacks {', '.join(sorted(set(g.nodes) - set(gf.nodes)))}")
    rng = np.random.default_rng(seed)
    results = [True] * (len(parsed) - 1)
    out: list[StepResult | None] = [None] * (len(parsed) - 1)
    for _ in range(draws):
        nodes, joint = random_factorizing_joint(g, rng)
        fjoint = None
        if gf is not None:
            fnodes, fjoint = random_factorizing_joint(gf, rng)
            fjoint = np.transpose(fjoint, [fnodes.index(v) for v in nodes])
        ev = _Evaluator(g, dict(bindings), nodes, joint, {}, text, fjoint)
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
    graphs = {"p": g, "f": gf if gf is not None else g}
    for i in range(len(parsed) - 1):
        nxt = parsed[i + 1]
        propto = tuple(ev.nodes_of(nxt.propto_in)) if nxt.propto_in else ()
        structural = _structural(graphs, ev, parsed[i].expr, nxt.expr, nxt.relation, propto)
        if out[i] is None:
            out[i] = StepResult(i, nxt.relation, str(parsed[i].expr), str(nxt.expr), nxt.note, True, structural=structural)
        else:
            out[i] = replace(out[i], structural=structural)  # type: ignore[arg-type]
    return DerivationResult(tuple(out), dict(bindings), len(g.nodes), draws)  # type: ignore[arg-type]


def _names(e: Expr) -> set[str]:
    """The density names (``p``, ``f``) an expression uses."""
    out = {e.name} if e.kind == "p" else set()
    for a in e.args:
        out |= _names(a)
    return out


def _refs(e: Expr) -> list[Ref]:
    out = [*e.head, *e.given, *e.over]
    for a in e.args:
        out += _refs(a)
    return out

