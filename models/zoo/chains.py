"""The thesis's derivation chains, encoded step by step on the model each cites, and checked by
:mod:`models.derivation` (issue 17). The verdicts go to ``docs/derivations.md`` (``pgm-snake
verify --markdown``), which a test keeps current.

Encoded so far: chapter 3's posterior (3.3)-(3.8) on CenBC (Fig. 3.1), chapter 4's
(4.2)-(4.9) on the clustered DecBC model (Fig. 4.2a), and chapter 5's (5.1)-(5.5) (as printed,
and corrected: the printed (5.1) and (5.2) are wrong), (5.6)-(5.9) and (5.11)-(5.14) on the per-link DisBC
model (Fig. 5.2), and chapter 6's (6.2)-(6.6) on the CCRL coach model (Fig. 6.2), both
readings, and chapter 7's (7.2)-(7.6) (as printed, where (7.4) repeats a factor, and corrected)
and (7.7)-(7.9) on the DCRL link coach model (Fig. 7.4a). Chapter 5's is checked at t = 1 (where
q[1:t-1] is empty): t = 2 would need 28 binary variables. Chapter 7's posterior at t = 2 has 24,
the numeric limit, and is checked on one random distribution per step.
"""

# ruff: noqa: E501 - a derivation is one step per line, as the thesis prints it
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from models.derivation import DerivationResult, check_derivation
from models.zoo.thesis import THESIS_MODELS

__all__ = ["ThesisChain", "THESIS_CHAINS", "check_chains"]


@dataclass(frozen=True)
class ThesisChain:
    equations: str
    model: str
    title: str
    text: str
    t: int = 2
    draws: int = 3  # random distributions per step (1 for the unrollings near the numeric limit)


THESIS_CHAINS: tuple[ThesisChain, ...] = (
    ThesisChain("(3.3)-(3.8)", "cenbc", "CenBC's joint posterior", """
p(O[0:t], X[0:t+1] | Q[1:t])
= p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) p(O[0:t-1], X[0:t+1] | Q[1:t])            # (3.3) the chain rule
= p(O[t] | X[t+1], X[t]) p(O[0:t-1], X[0:t+1] | Q[1:t])                          # (3.4) by (3.2a)
= p(O[t] | X[t+1], X[t]) p(Q[t] | O[0:t-1], X[0:t+1], Q[1:t-1]) p(O[0:t-1], X[0:t+1] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (3.5) Bayes' rule
= p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | O[0:t-1], X[0:t]) p(O[0:t-1], X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (3.6) by (3.2b), and X[t+1] independent of Q[1:t-1] given O[0:t-1], X[0:t] (not stated)
= p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) p(O[0:t-1], X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (3.7) by (3.2c)
∝_{O[0:t], X[0:t+1]} p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) p(O[0:t-1], X[0:t] | Q[1:t-1])   # (3.8) the denominator is free of the states
"""),
    ThesisChain("(4.2)-(4.9)", "decbc-clustered", "DecBC's marginal posterior", """
p(X[0:t+1] | Q[1:t])
= int p(O[0:t+1], X[0:t+1] | Q[1:t]) d O[0:t+1]                                                   # (4.2)
= int p(O[t+1] | X[t+1], X[t]) p(O[0:t], X[0:t+1] | Q[1:t]) d O[0:t+1]                            # (4.3) by (4.1a)
= int p(O[t+1] | X[t+1], X[t]) p(Q[t] | X[t]) p(O[0:t], X[0:t+1] | Q[1:t-1]) / p(Q[t] | Q[1:t-1]) d O[0:t+1]   # (4.4) Bayes' rule, (4.1b)
= int p(O[t+1] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) p(O[0:t], X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1]) d O[0:t+1]   # (4.5)-(4.6) by (4.1c)
= (int p(O[t+1] | X[t+1], X[t]) d O[t+1]) p(Q[t] | X[t]) p(X[t+1] | X[t]) (int p(O[0:t], X[0:t] | Q[1:t-1]) d O[0:t]) / p(Q[t] | Q[1:t-1])   # (4.9) the integral separates
"""),
    ThesisChain("(5.1)-(5.5)", "disbc-link", "DisBC's per-link posterior, as printed", "\n" + """p(o[0:t,l], x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])
= p(o[t,l] | o[0:t-1,l], x[0:t+1,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # (5.1) as printed
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[1:t,l] | q[1:t,l-1], q[1:t,l+1])   # (5.2) as printed, by (5.2)
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t+1,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.3) by (5.3)
= p(o[t,l] | x[t+1,l], x[t,l]) p(x[t+1,l] | o[0:t-1,l], x[0:t,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.4) the chain rule
∝_{o[0:t,l], x[0:t+1,l]} p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.5) by (5.5), c_t
""", t=1),
    ThesisChain("(5.1)-(5.5)", "disbc-link", "DisBC's per-link posterior, corrected (the form the toolkit uses)", "\n" + """p(o[0:t,l], x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])
= p(o[t,l] | o[0:t-1,l], x[0:t+1,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) / p(q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # (5.1) corrected: the numerator has q[1:t]
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # (5.2) corrected: the denominator is p(q[1:t], q^A[1:t]); by (5.2)
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t+1,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.3) by (5.3)
= p(o[t,l] | x[t+1,l], x[t,l]) p(x[t+1,l] | o[0:t-1,l], x[0:t,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.4) the chain rule
∝_{o[0:t,l], x[0:t+1,l]} p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.5) by (5.5), c_t
""", t=1),
    ThesisChain("(5.11)-(5.14)", "disbc-link", "DisBC's marginal per-link posterior", "\n" + """p(x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])
= int p(o[0:t,l], x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1]) d o[0:t,l]   # (5.11) marginalisation
∝_{x[0:t+1,l]} int p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) d o[0:t,l]   # (5.12) by (5.5) (and (5.6)-(5.9) for the likelihood)
= p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) (int p(o[t,l] | x[t+1,l], x[t,l]) d o[t,l]) (int p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) d o[0:t-1,l])   # (5.13) by (5.13)
= p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) (int p(o[t,l] | x[t+1,l], x[t,l]) d o[t,l]) p(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.14)
""", t=1),
    ThesisChain("(5.6)-(5.9)", "disbc-link", "DisBC's observation likelihood and the inter-link likelihood", "\n" + """p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l])
= p(q[t,l] | x[t,l]) p(q[t,l-1], q[t,l+1] | x[t,l])                                              # (5.6)
= p(q[t,l] | x[t,l]) p(q[t,l-1] | x[t,l]) p(q[t,l+1] | x[t,l])                                   # (5.7)
= p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l], x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l], x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (5.8)
= p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (5.9) by (5.9)
""", t=1),
    ThesisChain("(7.2)-(7.4)", "dcrl-lcm", "DCRL's link coach posterior, as printed", "\n" + """p(x[0:t,l] | a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.2) Bayes' rule
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.3) by (7.3)
= p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.4) as printed: p(q | x) twice
""", t=2, draws=1),
    ThesisChain("(7.2)-(7.6)", "dcrl-lcm", "DCRL's link coach posterior, corrected (the form the toolkit uses)", "\n" + """p(x[0:t,l] | a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.2) Bayes' rule
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.3) by (7.3)
= p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.4) corrected: p(q | x) once; by (7.4)
= p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(x[0:t-1,l] | a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1])   # (7.5) corrected
∝_{x[0:t,l]} p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(x[0:t-1,l] | a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1])   # (7.6) corrected, k_c
""",
                t=2, draws=1),
    ThesisChain("(7.7)-(7.9)", "dcrl-lcm", "DCRL's neighbours' observations", "\n" + """p(q[t,l-1], q[t,l+1] | x[t,l])
= p(q[t,l-1] | x[t,l]) p(q[t,l+1] | x[t,l])                                                      # (7.7) by (7.7)
= (int p(q[t,l-1] | x[t,l], x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l], x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (7.8)
= (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (7.9) by (7.9)
""", t=1),
    ThesisChain("(6.2)-(6.6)", "ccrl-coach", "CCRL's coach posterior", "\n" + """p(x[0:t] | q[1:t-1], a[1:t-1], o[1:t-1])
= p(x[t], q[t-1], a[t-1], o[t-1] | x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) p(x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[1:t-1], a[1:t-1], o[1:t-1])   # (6.2) Bayes' rule
= p(x[t], q[t-1], a[t-1], o[t-1] | x[t-1]) p(x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[1:t-1], a[1:t-1], o[1:t-1])   # (6.3) by (6.3)
= p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1]) p(x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[1:t-1], a[1:t-1], o[1:t-1])   # (6.4) by (6.4)
= p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1]) p(x[0:t-1] | q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[t-1], a[t-1], o[t-1] | q[1:t-2], a[1:t-2], o[1:t-2])   # (6.5)
∝_{x[0:t]} p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1]) p(x[0:t-1] | q[1:t-2], a[1:t-2], o[1:t-2])   # (6.6) k_c
""", t=3),
)


@lru_cache(maxsize=4)
def check_chains(draws: int = 3) -> tuple[tuple[ThesisChain, str, DerivationResult], ...]:
    """Every chain on its model in both readings: (chain, reading, result); computed once."""
    out = []
    for chain in THESIS_CHAINS:
        for reading in ("figure", "derivation"):
            model = THESIS_MODELS[chain.model](reading)
            out.append((chain, reading, check_derivation(model, chain.text, draws=min(draws, chain.draws), t=chain.t)))
    return tuple(out)
