"""The thesis's notation, parsed: node references, edge templates and claims.

A hand-written tokenizer and recursive-descent parser; user text is never evaluated.
Grammar (whitespace is free)::

    claim       := set INDEP set ["|" set]                       # A _||_ B | C
                 | prob "=" prob {prob}                          # p(A|B) = p(A|C) ...
    prob        := ("p" | "f") "(" set ["|" set] ")"
    set         := ref {"," ref}
    ref         := NAME ["[" item {"," item} "]"]                # x, x[t], x[0:t-1,2]
    item        := expr [":" expr]                               # inclusive range
    expr        := atom {("+" | "-") atom}                       # t, t+1, l-1, 3
    edge        := ref ("->" | "<-" | "--") ref
    INDEP       := "_||_" | "⊥⊥" | "⊥" | "⫫"

>>> parse_claim("x[t+1] _||_ x[0:t-1] | x[t]").kind
'independence'
>>> str(parse_ref("x[0:t-1,l+1]"))
'x[0:t-1,l+1]'
>>> parse_claim("p(a | b) = p(a | )")
Traceback (most recent call last):
...
models.errors.ClaimSyntaxError: expected a node name, found ')' at position 17:
  p(a | b) = p(a | )
                   ^
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from models.errors import ClaimSyntaxError

__all__ = [
    "IndexExpr",
    "IndexItem",
    "Ref",
    "Prob",
    "Claim",
    "EdgeTemplate",
    "parse_claim",
    "parse_ref",
    "parse_set",
    "parse_edge",
    "parse_family",
]

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<indep>_\|\|_|⊥⊥|⊥|⫫)
  | (?P<arrow>->)
  | (?P<backarrow><-)
  | (?P<line>--)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<int>[0-9]+)
  | (?P<punct>[\[\],:+\-()|=])
    """,
    re.VERBOSE,
)


@dataclass(frozen=True)
class Token:
    kind: str
    value: str
    pos: int


def _tokenize(text: str) -> list[Token]:
    tokens: list[Token] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN_RE.match(text, pos)
        if m is None:
            raise ClaimSyntaxError(f"unexpected character {text[pos]!r}", text, pos)
        kind = m.lastgroup or ""
        if kind != "ws":
            value = m.group()
            tokens.append(Token(value if kind == "punct" else kind, value, pos))
        pos = m.end()
    tokens.append(Token("end", "", len(text)))
    return tokens


@dataclass(frozen=True)
class IndexExpr:
    """An index: ``symbol + offset`` (``symbol`` is None for a literal)."""

    symbol: str | None
    offset: int

    def evaluate(self, bindings: dict[str, int]) -> int:
        if self.symbol is None:
            return self.offset
        return bindings[self.symbol] + self.offset

    def __str__(self) -> str:
        if self.symbol is None:
            return str(self.offset)
        if self.offset == 0:
            return self.symbol
        return f"{self.symbol}{self.offset:+d}"


@dataclass(frozen=True)
class IndexItem:
    """One bracketed index: a single expression or an inclusive range ``start:stop``."""

    start: IndexExpr
    stop: IndexExpr | None = None

    @property
    def symbols(self) -> set[str]:
        return {e.symbol for e in (self.start, self.stop) if e is not None and e.symbol}

    @property
    def is_literal(self) -> bool:
        return not self.symbols

    def bounds(self, bindings: dict[str, int]) -> tuple[int, int]:
        lo = self.start.evaluate(bindings)
        hi = lo if self.stop is None else self.stop.evaluate(bindings)
        return lo, hi

    def __str__(self) -> str:
        return str(self.start) if self.stop is None else f"{self.start}:{self.stop}"


@dataclass(frozen=True)
class Ref:
    """A node reference such as ``x[0:t-1,2]``; ``pos`` is its offset in the source text."""

    name: str
    indices: tuple[IndexItem, ...] = ()
    pos: int = 0

    @property
    def symbols(self) -> set[str]:
        return set().union(*(i.symbols for i in self.indices)) if self.indices else set()

    def __str__(self) -> str:
        if not self.indices:
            return self.name
        return f"{self.name}[{','.join(map(str, self.indices))}]"


@dataclass(frozen=True)
class Prob:
    """``p(head | given)``."""

    head: tuple[Ref, ...]
    given: tuple[Ref, ...] = ()

    def __str__(self) -> str:
        head = ", ".join(map(str, self.head))
        return f"p({head} | {', '.join(map(str, self.given))})" if self.given else f"p({head})"


@dataclass(frozen=True)
class Claim:
    """A parsed claim.

    ``kind`` is ``"independence"`` (``x _||_ y | z``), ``"equality"`` (``p(A|B) = p(A|C)``,
    meaning ``A _||_ B minus C | C``) or ``"factorization"``
    (``p(A1, ..., Ak | C) = p(A1 | C) ... p(Ak | C)``, mutual independence given ``C``).
    """

    kind: Literal["independence", "equality", "factorization"]
    text: str
    x: tuple[Ref, ...] = ()
    y: tuple[Ref, ...] = ()
    z: tuple[Ref, ...] = ()
    lhs: Prob | None = None
    rhs: tuple[Prob, ...] = ()

    @property
    def refs(self) -> tuple[Ref, ...]:
        if self.kind == "independence":
            return (*self.x, *self.y, *self.z)
        assert self.lhs is not None
        out = [*self.lhs.head, *self.lhs.given]
        for p in self.rhs:
            out += [*p.head, *p.given]
        return tuple(out)

    @property
    def symbols(self) -> set[str]:
        return set().union(*(r.symbols for r in self.refs))


@dataclass(frozen=True)
class EdgeTemplate:
    """``tail -> head`` or ``tail -- head`` (``<-`` is turned round)."""

    tail: Ref
    head: Ref
    kind: Literal["->", "--"]
    text: str

    def __str__(self) -> str:
        return f"{self.tail} {self.kind} {self.head}"


class _Parser:
    def __init__(self, text: str):
        if not isinstance(text, str):
            raise TypeError(f"expected a string, got {type(text).__name__}")
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0

    @property
    def tok(self) -> Token:
        return self.tokens[self.i]

    def peek(self, k: int = 1) -> Token:
        return self.tokens[min(self.i + k, len(self.tokens) - 1)]

    def fail(self, what: str, tok: Token | None = None) -> ClaimSyntaxError:
        tok = tok or self.tok
        found = "the end of the text" if tok.kind == "end" else repr(tok.value)
        return ClaimSyntaxError(f"expected {what}, found {found}", self.text, tok.pos)

    def expect(self, kind: str, what: str) -> Token:
        if self.tok.kind != kind:
            raise self.fail(what)
        tok = self.tok
        self.i += 1
        return tok

    def accept(self, kind: str) -> Token | None:
        if self.tok.kind == kind:
            tok = self.tok
            self.i += 1
            return tok
        return None

    def end(self) -> None:
        if self.tok.kind != "end":
            raise ClaimSyntaxError(
                f"unexpected {self.tok.value!r} after a complete expression",
                self.text,
                self.tok.pos,
            )

    # -- pieces
    def expr(self) -> IndexExpr:
        symbol: str | None = None
        offset = 0
        sign = 1
        first = True
        while True:
            tok = self.tok
            if tok.kind == "int":
                offset += sign * int(tok.value)
            elif tok.kind == "name":
                if sign < 0:
                    raise ClaimSyntaxError("an index symbol cannot be subtracted", self.text, tok.pos)
                if symbol is not None:
                    raise ClaimSyntaxError(
                        f"an index may use one symbol; found {symbol!r} and {tok.value!r}",
                        self.text,
                        tok.pos,
                    )
                symbol = tok.value
            else:
                raise self.fail("an index (a number or a symbol such as t)" if first else "a number")
            self.i += 1
            first = False
            if self.accept("+"):
                sign = 1
            elif self.accept("-"):
                sign = -1
            else:
                return IndexExpr(symbol, offset)

    def item(self) -> IndexItem:
        start = self.expr()
        if self.accept(":"):
            return IndexItem(start, self.expr())
        return IndexItem(start)

    def ref(self) -> Ref:
        tok = self.expect("name", "a node name")
        items: list[IndexItem] = []
        if self.accept("["):
            items.append(self.item())
            while self.accept(","):
                items.append(self.item())
            if self.tok.kind != "]":
                raise self.fail("',' or ']'")
            self.i += 1
        return Ref(tok.value, tuple(items), tok.pos)

    def set(self, stop: tuple[str, ...]) -> tuple[Ref, ...]:
        refs = [self.ref()]
        while self.accept(","):
            refs.append(self.ref())
        if self.tok.kind not in stop:
            raise self.fail(" or ".join(f"'{s}'" if s != "end" else "the end" for s in (",", *stop)))
        return tuple(refs)

    def prob(self) -> Prob:
        tok = self.tok
        if not (tok.kind == "name" and tok.value in ("p", "f") and self.peek().kind == "("):
            raise self.fail("a density such as p(A | B)")
        self.i += 2
        head = self.set(("|", ")"))
        given: tuple[Ref, ...] = ()
        if self.accept("|"):
            given = self.set((")",))
        self.expect(")", "')'")
        return Prob(head, given)

    def claim(self) -> Claim:
        tok = self.tok
        if tok.kind == "name" and tok.value in ("p", "f") and self.peek().kind == "(":
            lhs = self.prob()
            self.expect("=", "'='")
            rhs = [self.prob()]
            while self.tok.kind == "name":
                rhs.append(self.prob())
            self.end()
            kind = "equality" if len(rhs) == 1 else "factorization"
            return Claim(kind, self.text, lhs=lhs, rhs=tuple(rhs))
        x = self.set(("indep",))
        self.expect("indep", "'_||_'")
        y = self.set(("|", "end"))
        z: tuple[Ref, ...] = ()
        if self.accept("|"):
            z = self.set(("end",))
        self.end()
        return Claim("independence", self.text, x=x, y=y, z=z)

    def edge(self) -> EdgeTemplate:
        a = self.ref()
        tok = self.tok
        if tok.kind not in ("arrow", "backarrow", "line"):
            raise self.fail("'->', '<-' or '--'")
        self.i += 1
        b = self.ref()
        self.end()
        if tok.kind == "backarrow":
            return EdgeTemplate(b, a, "->", self.text)
        return EdgeTemplate(a, b, "->" if tok.kind == "arrow" else "--", self.text)


def parse_claim(text: str) -> Claim:
    """Parse a claim; a malformed one raises :class:`ClaimSyntaxError` pointing at the spot."""
    return _Parser(text).claim()


def parse_ref(text: str) -> Ref:
    """Parse one node reference such as ``x[0:t-1,2]``."""
    p = _Parser(text)
    ref = p.ref()
    p.end()
    return ref


def parse_set(text: str) -> tuple[Ref, ...]:
    """Parse a comma-separated list of node references."""
    p = _Parser(text)
    refs = p.set(("end",))
    p.end()
    return refs


def parse_family(text: str) -> Prob:
    """Parse a family ``child | parent, ...`` (or ``p(child | parents)``), as densities are attached
    to a model: one child, any number of parents.

    >>> str(parse_family("x[t+1,l] | x[t,l]"))
    'p(x[t+1,l] | x[t,l])'
    >>> parse_family("x[t], y[t] | z[t]")
    Traceback (most recent call last):
    ...
    models.errors.ClaimSyntaxError: a density is attached to one child; found 2 before '|' at position 0:
      x[t], y[t] | z[t]
      ^
    """
    p = _Parser(text)
    if p.tok.kind == "name" and p.tok.value in ("p", "f") and p.peek().kind == "(":
        prob = p.prob()
        p.end()
    else:
        head = p.set(("|", "end"))
        given: tuple[Ref, ...] = ()
        if p.accept("|"):
            given = p.set(("end",))
        p.end()
        prob = Prob(head, given)
    if len(prob.head) != 1:
        raise ClaimSyntaxError(f"a density is attached to one child; found {len(prob.head)} before '|'", text, prob.head[0].pos)
    return prob


def parse_edge(text: str) -> EdgeTemplate:
    """Parse an edge template such as ``x[t,l] -- x[t,l+1]``."""
    return _Parser(text).edge()
