"""The thesis's derivation chains, encoded step by step on the model each cites, and checked by
:mod:`models.derivation` (issue 17). The verdicts go to ``docs/derivations.md`` (``pgm-snake
verify --markdown``), which a test keeps current; each chain's ``summary`` says in words what
holds, under what, what is wrong as printed and the correction the toolkit uses.

Encoded: chapter 3's posterior (3.3)-(3.8) and weights (3.9)-(3.11) on CenBC (Fig. 3.1);
chapter 4's posterior (4.2)-(4.10) on the clustered DecBC model (Fig. 4.2a), the MNSF's
decoupling (4.11)-(4.13) on Fig. 4.1, the decoupled stimulus (4.14)-(4.15) on one object group
(Figs. 4.3, 4.5) and the weights (4.16)-(4.18); chapter 5's (5.1)-(5.5) (as printed and
corrected), (5.6)-(5.9), (5.11)-(5.14) and the weights (5.15)-(5.17) on the per-link DisBC model
(Fig. 5.2); chapter 6's (6.2)-(6.6) and the modulated dynamics (6.7)-(6.8) on the CCRL coach
model (Fig. 6.2), and (6.7) on the full model (Fig. 6.1); chapter 7's (7.2)-(7.6) (as printed and
corrected), (7.7)-(7.9) and (7.10)-(7.11) (as printed and corrected) on the DCRL link coach model
(Fig. 7.4a). (4.19) is (4.13) with (4.15) substituted, both checked here; the sample sums of
(5.17) (over a neighbour's particles) are Monte Carlo estimates that binary variables cannot
express. Proposal densities are written ``f(...)`` (:func:`models.derivation.check_derivation`).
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
    draws: int = 3  # random distributions per step
    summary: str = ""  # the verdict in words: what holds, under what, what is wrong as printed and the correction


THESIS_CHAINS: tuple[ThesisChain, ...] = (
    ThesisChain("(3.3)-(3.8)", "cenbc", "CenBC's joint posterior", """
p(O[0:t], X[0:t+1] | Q[1:t])
= p(O[t] | O[0:t-1], X[0:t+1], Q[1:t]) p(O[0:t-1], X[0:t+1] | Q[1:t])            # (3.3) the chain rule
= p(O[t] | X[t+1], X[t]) p(O[0:t-1], X[0:t+1] | Q[1:t])                          # (3.4) by (3.2a)
= p(O[t] | X[t+1], X[t]) p(Q[t] | O[0:t-1], X[0:t+1], Q[1:t-1]) p(O[0:t-1], X[0:t+1] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (3.5) Bayes' rule
= p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | O[0:t-1], X[0:t]) p(O[0:t-1], X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (3.6) by (3.2b), and X[t+1] independent of Q[1:t-1] given O[0:t-1], X[0:t] (not stated)
= p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) p(O[0:t-1], X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (3.7) by (3.2c)
∝_{O[0:t], X[0:t+1]} p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) p(O[0:t-1], X[0:t] | Q[1:t-1])   # (3.8) the denominator is free of the states
""",
                summary='Holds in both readings. (3.6) uses, besides (3.2b), that X[t+1] is independent of Q[1:t-1] given O[0:t-1], X[0:t], which the text does not state; it holds (the structural method names it).'),
    ThesisChain("(3.9)-(3.11)", "cenbc", "CenBC's importance weights", """
p(O[0:t], X[0:t+1] | Q[1:t]) / f(O[0:t], X[0:t+1] | Q[1:t])                                                         # (3.9) the weight, up to a constant
= p(O[0:t], X[0:t+1] | Q[1:t]) / (f(O[t], X[t+1] | O[0:t-1], X[0:t], Q[1:t]) f(O[0:t-1], X[0:t] | Q[1:t]))            # (3.10) the chain rule
= p(O[0:t], X[0:t+1] | Q[1:t]) / (f(O[t], X[t+1] | X[t]) f(O[0:t-1], X[0:t] | Q[1:t-1]))                              # (3.10) the Markov properties: of the proposal, not of Fig. 3.1
∝_{O[0:t], X[0:t+1]} p(O[0:t-1], X[0:t] | Q[1:t-1]) / f(O[0:t-1], X[0:t] | Q[1:t-1]) p(O[t] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) / f(O[t], X[t+1] | X[t])   # (3.11) by (3.8): w_t = w_(t-1) times the incremental weight
""",
                summary="Holds with f a proposal that does not look at the observations (the dynamics, the thesis's choice). The two Markov properties of (3.10) are properties of that proposal, not of Fig. 3.1: for the model's own distribution the first fails (the claims table, witness X[1] -> Q[1]). (3.11) substitutes (3.8), so it is judged numerically only."),
    ThesisChain("(4.2)-(4.9)", "decbc-clustered", "DecBC's marginal posterior", """
p(X[0:t+1] | Q[1:t])
= int p(O[0:t+1], X[0:t+1] | Q[1:t]) d O[0:t+1]                                                   # (4.2)
= int p(O[t+1] | X[t+1], X[t]) p(O[0:t], X[0:t+1] | Q[1:t]) d O[0:t+1]                            # (4.3) by (4.1a)
= int p(O[t+1] | X[t+1], X[t]) p(Q[t] | X[t]) p(O[0:t], X[0:t+1] | Q[1:t-1]) / p(Q[t] | Q[1:t-1]) d O[0:t+1]   # (4.4) Bayes' rule, (4.1b)
= int p(O[t+1] | X[t+1], X[t]) p(Q[t] | X[t]) p(X[t+1] | X[t]) p(O[0:t], X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1]) d O[0:t+1]   # (4.5)-(4.6) by (4.1c)
= (int p(O[t+1] | X[t+1], X[t]) d O[t+1]) p(Q[t] | X[t]) p(X[t+1] | X[t]) (int p(O[0:t], X[0:t] | Q[1:t-1]) d O[0:t]) / p(Q[t] | Q[1:t-1])   # (4.9) the integral separates
= p(Q[t] | X[t]) p(X[t+1] | X[t]) (int p(O[t+1] | X[t+1], X[t]) d O[t+1]) p(X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # (4.10) the MNSF and the posterior without integral
= p(Q[t] | X[t]) p(X[t+1] | X[t]) p(X[0:t] | Q[1:t-1]) / p(Q[t] | Q[1:t-1])   # not printed: the MNSF is 1 (a conditional density integrated over its head)
""",
                summary="Holds in both readings, (4.10) included. But the MNSF of (4.10) is the integral of a conditional density over its own head, so it is 1 for every state: the last step, which the thesis does not print, checks this. As derived, the posterior over the states does not depend on the objects. The objects enter only because (4.13) evaluates the stimulus densities at the observed objects, i.e. treats O as observed. The toolkit's filters do the same: the input factor is the density at the observed objects."),
    ThesisChain("(4.11)-(4.13)", "decbc-full", "DecBC's MNSF decoupled by object groups", """
int p(o[t+1,1:5] | x[t+1], x[t]) d o[t+1,1:5]                                                                            # the MNSF of (4.10), objects o^1..o^5
= int p(o[t+1,1] | x[t+1], x[t]) p(o[t+1,2] | x[t+1], x[t]) p(o[t+1,3:5] | x[t+1], x[t]) d o[t+1,1:5]                    # (4.11) the groups K1={1}, K2={2}, K3={3,4,5} independent given the states
= (int p(o[t+1,1] | x[t+1,1], x[t,1]) d o[t+1,1]) (int p(o[t+1,2] | x[t+1,3], x[t,3]) d o[t+1,2]) (int p(o[t+1,3:5] | x[t+1,4:6], x[t,4:6]) d o[t+1,3:5])   # (4.12) each group on the links it touches
= 1                                                                                                                      # not printed: each integral is 1
≈ p(o[t+1,1] | x[t+1,1], x[t,1]) p(o[t+1,2] | x[t+1,3], x[t,3]) (p(o[t+1,3] | x[t+1,4], x[t,4]) + p(o[t+1,4] | x[t+1,5], x[t,5]) + p(o[t+1,5] | x[t+1,6], x[t,6]))   # (4.13) the integral replaced by the sum of the stimuli at the observed objects
""", t=0,
                summary='Under the integral, (4.11) and (4.12) hold in both readings only because both sides are 1. Pointwise they need the claims (4.11)-(4.12) of the table, which fail in the figure reading. (4.13) is labelled an approximation: it replaces the integral (1) by the product over groups of the sum of the densities at the observed objects. That is no estimate of the integral (there is no 1/K, and the objects are not samples of the density). It is the likelihood of the observed objects, with the sum acting as an OR inside each group.'),
    ThesisChain("(4.14)-(4.15)", "decbc-stimulus", "DecBC's decoupled stimulus density along a group of three links", """
p(o[t] | v[t,1:3])                                                                                      # (4.14) the stimulus density on the increments v of the links L(k)
= p(v[t,2] | v[t,1], o[t]) p(v[t,3] | v[t,2], o[t]) / (p(v[t,2] | v[t,1]) p(v[t,3] | v[t,2])) p(o[t] | v[t,1])   # (4.15) link-constraint ratios times the object-link stimulus
""", t=0,
                summary="Wrong in both readings when the object depends on every link of its group, as (4.12) has it. In the figure reading the object is a common parent of the increments, so they are no Markov chain once it is summed out: the link constraint is wrong. In the derivation reading it is a common child, so they are no Markov chain given it: the stimulus propagation is wrong. (4.15) is an identity when the object depends on one link only, and then every link-constraint ratio is 1 (tests/models/test_derivation.py checks both). Both premises are in the claims table under (4.15)."),
    ThesisChain("(4.16)-(4.18)", "decbc-clustered", "DecBC's importance weights", """
p(X[0:t+1] | Q[1:t]) / f(X[0:t+1] | Q[1:t])                                                                   # (4.16) the weight, c^w aside
= p(X[0:t+1] | Q[1:t]) / (f(X[t+1] | X[0:t], Q[1:t]) f(X[0:t] | Q[1:t]))                                       # (4.17) the chain rule
= p(X[0:t+1] | Q[1:t]) / (f(X[t+1] | X[t]) f(X[0:t] | Q[1:t-1]))                                               # (4.17) the Markov properties: of the proposal, not of Fig. 4.2
∝_{X[0:t+1]} p(X[0:t] | Q[1:t-1]) / f(X[0:t] | Q[1:t-1]) p(Q[t] | X[t]) p(X[t+1] | X[t]) / f(X[t+1] | X[t]) (int p(O[t+1] | X[t+1], X[t]) d O[t+1])   # (4.18) by (4.10): w_(t+1) = w_t c p(Q | X) p(X' | X) / f(X' | X) MNSF
""",
                summary="Holds, with f the proposal. As in (3.10), the properties of (4.17) are the proposal's, not those of Fig. 4.2. (4.18) substitutes (4.10), so it is judged numerically only; its MNSF is 1 (see (4.2)-(4.10))."),
    ThesisChain("(5.1)-(5.5)", "disbc-link", "DisBC's per-link posterior, as printed", "\n" + """p(o[0:t,l], x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])
= p(o[t,l] | o[0:t-1,l], x[0:t+1,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # (5.1) as printed
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[1:t,l] | q[1:t,l-1], q[1:t,l+1])   # (5.2) as printed, by (5.2)
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t+1,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.3) by (5.3)
= p(o[t,l] | x[t+1,l], x[t,l]) p(x[t+1,l] | o[0:t-1,l], x[0:t,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.4) the chain rule
∝_{o[0:t,l], x[0:t+1,l]} p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.5) by (5.5), c_t
""", t=2,
                summary="Wrong as printed. (5.1)'s numerator must hold q[1:t] (printed: q[1:t-1]), and (5.2)'s denominator is p(q[1:t], q^A[1:t]) (printed: p(q[1:t] | q^A[1:t])). (5.3) fails only because it starts from them."),
    ThesisChain("(5.1)-(5.5)", "disbc-link", "DisBC's per-link posterior, corrected (the form the toolkit uses)", "\n" + """p(o[0:t,l], x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])
= p(o[t,l] | o[0:t-1,l], x[0:t+1,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) / p(q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # (5.1) corrected: the numerator has q[1:t]
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(o[0:t-1,l], x[0:t+1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # (5.2) corrected: the denominator is p(q[1:t], q^A[1:t]); by (5.2)
= p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t+1,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.3) by (5.3)
= p(o[t,l] | x[t+1,l], x[t,l]) p(x[t+1,l] | o[0:t-1,l], x[0:t,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / p(q[t,l], q[t,l-1], q[t,l+1] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.4) the chain rule
∝_{o[0:t,l], x[0:t+1,l]} p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.5) by (5.5), c_t
""", t=2,
                summary='Holds in both readings at t = 2.'),
    ThesisChain("(5.11)-(5.14)", "disbc-link", "DisBC's marginal per-link posterior", "\n" + """p(x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])
= int p(o[0:t,l], x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1]) d o[0:t,l]   # (5.11) marginalisation
∝_{x[0:t+1,l]} int p(o[t,l] | x[t+1,l], x[t,l]) p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) d o[0:t,l]   # (5.12) by (5.5) (and (5.6)-(5.9) for the likelihood)
= p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) (int p(o[t,l] | x[t+1,l], x[t,l]) d o[t,l]) (int p(o[0:t-1,l], x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) d o[0:t-1,l])   # (5.13) by (5.13)
= p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l]) p(x[t+1,l] | x[t,l]) (int p(o[t,l] | x[t+1,l], x[t,l]) d o[t,l]) p(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (5.14)
""", t=2,
                summary='Holds in both readings. (5.12) substitutes (5.5), so it is judged numerically only.'),
    ThesisChain("(5.6)-(5.9)", "disbc-link", "DisBC's observation likelihood and the inter-link likelihood", "\n" + """p(q[t,l], q[t,l-1], q[t,l+1] | x[t,l])
= p(q[t,l] | x[t,l]) p(q[t,l-1], q[t,l+1] | x[t,l])                                              # (5.6)
= p(q[t,l] | x[t,l]) p(q[t,l-1] | x[t,l]) p(q[t,l+1] | x[t,l])                                   # (5.7)
= p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l], x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l], x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (5.8)
= p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (5.9) by (5.9)
""", t=2,
                summary='Holds in both readings on the per-link model. On the full chain graph, (5.6)-(5.7) fail (the claims table).'),
    ThesisChain("(7.2)-(7.4)", "dcrl-lcm", "DCRL's link coach posterior, as printed", "\n" + """p(x[0:t,l] | a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.2) Bayes' rule
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.3) by (7.3)
= p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.4) as printed: p(q | x) twice
""", t=2,
                summary='Wrong as printed: (7.4) has p(q^{i,A(i)}_{t-1} | x^i_{t-1}) twice. In the figure reading (7.3) fails as well, as the claims table says.'),
    ThesisChain("(7.2)-(7.6)", "dcrl-lcm", "DCRL's link coach posterior, corrected (the form the toolkit uses)", "\n" + """p(x[0:t,l] | a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.2) Bayes' rule
= p(x[t,l], q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.3) by (7.3)
= p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(x[0:t-1,l], a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(a[1:t-1,l], o[1:t-1,l], q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1])   # (7.4) corrected: p(q | x) once; by (7.4)
= p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(x[0:t-1,l] | a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1]) / p(q[t-1,l], q[t-1,l-1], q[t-1,l+1], a[t-1,l], o[t-1,l] | a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1])   # (7.5) corrected
∝_{x[0:t,l]} p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) p(x[0:t-1,l] | a[1:t-2,l], o[1:t-2,l], q[1:t-2,l], q[1:t-2,l-1], q[1:t-2,l+1])   # (7.6) corrected, k_c
""",
                t=2,
                summary='With p(q | x) once, it holds in the derivation reading. In the figure reading (7.3) fails, as in the claims table.'),
    ThesisChain("(5.15)-(5.17)", "disbc-link", "DisBC's per-link importance weights", "\n" + """p(x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1]) / f(x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1])   # the weight, up to a constant
= p(x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1]) / (f(x[t+1,l] | x[0:t,l], q[1:t,l], q[1:t,l-1], q[1:t,l+1]) f(x[0:t,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1]))   # (5.15) the chain rule
= p(x[0:t+1,l] | q[1:t,l], q[1:t,l-1], q[1:t,l+1]) / (f(x[t+1,l] | x[t,l]) f(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]))   # (5.15) the Markov properties: of the proposal
∝_{x[0:t+1,l]} p(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / f(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1]) p(x[t+1,l] | x[t,l]) / f(x[t+1,l] | x[t,l]) (int p(o[t,l] | x[t+1,l], x[t,l]) d o[t,l])   # (5.16) by (5.14) and (5.9)
= p(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / f(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1]) p(x[t+1,l] | x[t,l]) / f(x[t+1,l] | x[t,l])   # not printed: the environmental input function is 1
≈ p(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) / f(x[0:t,l] | q[1:t-1,l], q[1:t-1,l-1], q[1:t-1,l+1]) p(q[t,l] | x[t,l]) (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1]) p(x[t+1,l] | x[t,l]) / f(x[t+1,l] | x[t,l]) p(o[t,l] | x[t+1,l], x[t,l])   # (5.17) the object integral replaced by the density at the observed object (the neighbours' integrals by sample sums, not expressible here)
""", t=2,
                summary="Holds, with f the proposal: the properties of (5.15) are the proposal's. The environmental input function of (5.16), the integral of p(o | x[t+1], x[t]) over o, is 1, like the MNSF. (5.17) replaces it by the density at the observed object: an approximation, as labelled, and the only place where the objects enter. The neighbours' integrals of (5.17) become sums over their samples, a Monte Carlo estimate that binary variables cannot express."),
    ThesisChain("(6.7)-(6.8)", "ccrl-coach", "CCRL's modulated dynamics", """
p(x[t], a[t-1] | x[t-1])
= p(x[t] | a[t-1], x[t-1]) p(a[t-1] | x[t-1])                                   # the chain rule
∝_{x[t], x[t-1]} p(x[t] | a[t-1], x[t-1])                                        # (6.7)-(6.8) the Gaussian of x_t around x_(t-1) + k a: drops p(a | x_(t-1))
""",
                summary='(6.7) writes the joint p(x_t, a_(t-1) | x_(t-1)) as a Gaussian of x_t alone, which drops p(a_(t-1) | x_(t-1)). On the coach model the action has no parents, so this is exact up to a constant.'),
    ThesisChain("(6.7)-(6.8)", "ccrl-full", "CCRL's modulated dynamics, where the agent's policy acts", """
p(x[t], a[t-1] | x[t-1])
= p(x[t] | a[t-1], x[t-1]) p(a[t-1] | x[t-1])                                   # the chain rule
∝_{x[t], x[t-1]} p(x[t] | a[t-1], x[t-1])                                        # (6.7)-(6.8) drops p(a | x_(t-1)): exact only if the action is independent of the coach state
""",
                summary="On the full CCRL model (Fig. 6.1, beyond the thesis's coach model) the action depends on the coach state through the policy (witness a[1] <- s[1] <- q[1] <- x[1]). Dropping p(a | x_(t-1)) then changes the weights: the coach treats the action as an input."),
    ThesisChain("(7.10)-(7.11)", "dcrl-lcm", "DCRL's link coach posterior with the neighbours, as printed", "\n" + """p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l])   # (7.6) corrected, the terms that change
= p(q[t-1,l] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (7.10) as printed: the neighbours at t, the rest at t-1
""", t=2,
                summary="Wrong as printed: (7.10) puts the neighbours' observations and states at t and the rest at t-1 (a shifted time index). With (7.7)-(7.9) applied at t-1 it holds (the corrected chain)."),
    ThesisChain("(7.10)-(7.11)", "dcrl-lcm", "DCRL's link coach posterior with the neighbours, corrected", "\n" + """p(q[t-1,l], q[t-1,l-1], q[t-1,l+1] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l])   # (7.6) corrected, the terms that change
= p(q[t-1,l] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l], a[t-1,l] | x[t-1,l]) (int p(q[t-1,l-1] | x[t-1,l-1]) p(x[t-1,l-1] | x[t-1,l]) d x[t-1,l-1]) (int p(q[t-1,l+1] | x[t-1,l+1]) p(x[t-1,l+1] | x[t-1,l]) d x[t-1,l+1])   # (7.10) corrected: (7.7)-(7.9) at t-1
∝_{x[t,l], x[t-1,l]} p(q[t-1,l] | x[t-1,l]) p(o[t-1,l] | x[t-1,l]) p(x[t,l] | a[t-1,l], x[t-1,l]) (int p(q[t-1,l-1] | x[t-1,l-1]) p(x[t-1,l-1] | x[t-1,l]) d x[t-1,l-1]) (int p(q[t-1,l+1] | x[t-1,l+1]) p(x[t-1,l+1] | x[t-1,l]) d x[t-1,l+1])   # (7.11) the modulated dynamics as the Gaussian of x_t: drops p(a | x_(t-1))
""", t=2,
                summary='Holds in both readings. (7.11) drops p(a | x_(t-1)) like (6.7), which is exact on the link coach model, where the action has no parents.'),
    ThesisChain("(7.7)-(7.9)", "dcrl-lcm", "DCRL's neighbours' observations", "\n" + """p(q[t,l-1], q[t,l+1] | x[t,l])
= p(q[t,l-1] | x[t,l]) p(q[t,l+1] | x[t,l])                                                      # (7.7) by (7.7)
= (int p(q[t,l-1] | x[t,l], x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l], x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (7.8)
= (int p(q[t,l-1] | x[t,l-1]) p(x[t,l-1] | x[t,l]) d x[t,l-1]) (int p(q[t,l+1] | x[t,l+1]) p(x[t,l+1] | x[t,l]) d x[t,l+1])   # (7.9) by (7.9)
""", t=2,
                summary='Holds in both readings.'),
    ThesisChain("(6.2)-(6.6)", "ccrl-coach", "CCRL's coach posterior", "\n" + """p(x[0:t] | q[1:t-1], a[1:t-1], o[1:t-1])
= p(x[t], q[t-1], a[t-1], o[t-1] | x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) p(x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[1:t-1], a[1:t-1], o[1:t-1])   # (6.2) Bayes' rule
= p(x[t], q[t-1], a[t-1], o[t-1] | x[t-1]) p(x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[1:t-1], a[1:t-1], o[1:t-1])   # (6.3) by (6.3)
= p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1]) p(x[0:t-1], q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[1:t-1], a[1:t-1], o[1:t-1])   # (6.4) by (6.4)
= p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1]) p(x[0:t-1] | q[1:t-2], a[1:t-2], o[1:t-2]) / p(q[t-1], a[t-1], o[t-1] | q[1:t-2], a[1:t-2], o[1:t-2])   # (6.5)
∝_{x[0:t]} p(q[t-1] | x[t-1]) p(o[t-1] | x[t-1]) p(x[t], a[t-1] | x[t-1]) p(x[0:t-1] | q[1:t-2], a[1:t-2], o[1:t-2])   # (6.6) k_c
""", t=3,
                summary='Holds in the derivation reading. In the figure reading (6.3) fails, as the claims table says.'),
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
