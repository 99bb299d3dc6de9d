"""The thesis's models and claims: hand-derived expectations for the key properties."""

from pathlib import Path

import pytest

from models import ModelSpecError
from models.zoo import DERIVATION_CLAIMS, READINGS, THESIS_MODELS, decompositions, thesis_model, verify
from models.zoo.derivations import to_markdown

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def rows():
    return verify()


def _row(rows, equation, model, reading, contains=""):
    (row,) = [r for r in rows if r.equation == equation and r.model == model and r.reading == reading and contains in r.claim]
    return row


def test_every_model_builds_in_both_readings():
    for key in THESIS_MODELS:
        for reading in READINGS:
            g = thesis_model(key, reading).unroll(3, **({"l": 1} if key.endswith(("link", "lcm", "lam")) else {}))
            assert len(g.nodes) > 0
    with pytest.raises(ModelSpecError, match="unknown thesis model"):
        thesis_model("nope")
    with pytest.raises(ModelSpecError, match="reading"):
        THESIS_MODELS["cenbc"]("sideways")


def test_every_claim_names_known_models():
    for c in DERIVATION_CLAIMS:
        assert set(c.models) <= set(THESIS_MODELS), c


def test_cenbc_markov_properties_hold_in_both_readings(rows):
    for eq in ("(3.2a)", "(3.2b)", "(3.2c)"):
        for reading in READINGS:
            assert _row(rows, eq, "cenbc", reading).holds


def test_proposal_properties_are_not_properties_of_the_model(rows):
    # f(X_{0:t} | Q_{1:t}) = f(X_{0:t} | Q_{1:t-1}) is a choice of importance density: in the
    # model Q_t is a child of X_t, which is the witness.
    r = _row(rows, "(3.10)", "cenbc", "derivation", "Q[1:t-1]")
    assert not r.holds and r.witness == "X[1] -> Q[1]"
    assert not _row(rows, "(4.17)", "decbc-clustered", "figure", "Q[1:t-1])").holds


def test_disbc_properties_hold_per_link_but_not_on_the_full_model(rows):
    for eq in ("(5.3)", "(5.5)", "(5.6)-(5.7)"):
        for reading in READINGS:
            assert _row(rows, eq, "disbc-link", reading).holds
            assert not _row(rows, eq, "disbc-full", reading).holds
    # (5.6)-(5.7) fails on the full model only for the middle link: through the lines between the
    # links one slice earlier (a path of the graph's own edges, preferred to one through married parents)
    r = _row(rows, "(5.6)-(5.7)", "disbc-full", "derivation")
    assert r.fails_at == "l = 2, t = 1..6"
    w = r.result.witness
    assert not w.married_edges and any(e.kind == "--" for e in w.edges)


def test_figure_and_derivation_readings_differ_for_objects(rows):
    # Objects drawn as causes get married to the other parents of the states they touch.
    assert not _row(rows, "(5.2)", "disbc-full", "figure").holds
    assert _row(rows, "(5.2)", "disbc-full", "derivation").holds
    assert not _row(rows, "(4.11)", "decbc-full", "figure").holds
    assert _row(rows, "(4.11)", "decbc-full", "derivation").holds


def test_coach_models_need_the_decomposition(rows):
    assert _row(rows, "(6.4)", "ccrl-coach", "figure").holds
    assert not _row(rows, "(6.4)", "ccrl-full", "derivation").holds  # the policy couples q and a
    assert _row(rows, "(7.4)", "dcrl-lcm", "derivation").holds
    assert _row(rows, "(7.3)", "dcrl-lcm", "derivation").holds
    assert not _row(rows, "(7.3)", "dcrl-lcm", "figure").holds


def test_decompositions_keep_every_node_and_edge():
    for d in decompositions():
        assert d.coverage.complete, d


def test_docs_derivations_is_up_to_date(rows):
    committed = (ROOT / "docs" / "derivations.md").read_text(encoding="utf-8")
    from models.zoo.chains import check_chains

    assert committed == to_markdown(rows, decompositions(), check_chains()), (
        "docs/derivations.md is stale: run `pgm-snake verify --markdown docs/derivations.md`"
    )


def test_zoo_corrections_of_the_review(rows):
    """(7.1): the DCRL agent state sees the adjacent links; (4.12) checked for every object group;
    the premise of (4.15) listed; (7.4) says it is a correction of the printed factorisation."""
    from models.zoo import thesis_model

    g = thesis_model("dcrl-full").unroll(2)
    assert {"q[1,1]", "q[1,2]", "q[1,3]", "o[1,2]"} <= set(g.parents("s[1,2]"))
    groups = [r for r in rows if r.equation == "(4.12)" and r.model == "decbc-full" and r.reading == "derivation"]
    assert len(groups) == 3 and all(r.holds for r in groups)
    premise = [r for r in rows if r.equation == "(4.15) premise"]
    assert premise and _row(rows, "(4.15) premise", "decbc-full", "derivation").holds
    assert "correction" in _row(rows, "(7.4)", "dcrl-lcm", "derivation").note
