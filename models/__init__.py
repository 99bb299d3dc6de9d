"""Graph objects and the model zoo: chain graphs, DBN templates, claims, the thesis's models.

>>> from models import DBN
>>> dbn = DBN(plates={"l": 2}).add("x[t,l] -> x[t+1,l]", "x[t,l] -- x[t,l+1]")
>>> dbn.check("x[t+1,1] _||_ x[0:t-1] | x[t]").holds
True
"""

from models.chain_graph import ChainGraph
from models.claims import ClaimResult, IndependenceTest, check_claim
from models.dbn import DBN, ClusteredModel, LinkDecomposition, RestrictedModel, TemporalModel, Variable
from models.errors import (
    ClaimError,
    ClaimSyntaxError,
    ConflictingEdgeError,
    GraphError,
    ModelSpecError,
    OverlappingSetsError,
    PartiallyDirectedCycleError,
    SelfLoopError,
    UnknownNodeError,
)
from models.notation import parse_claim
from models.separation import (
    WermuthConfiguration,
    Witness,
    anterior_set,
    chain_components,
    moral_graph,
    parents,
    separated,
    wermuth_configurations,
    witness,
)
from models.transforms import cluster, coverage, decompose_link

__all__ = [
    "ChainGraph", "DBN", "TemporalModel", "ClusteredModel", "RestrictedModel", "LinkDecomposition",
    "Variable", "ClaimResult", "IndependenceTest", "check_claim", "parse_claim",
    "chain_components", "parents", "anterior_set", "moral_graph", "wermuth_configurations",
    "WermuthConfiguration", "separated", "witness", "Witness", "cluster", "decompose_link", "coverage",
    "GraphError", "UnknownNodeError", "OverlappingSetsError", "SelfLoopError", "ConflictingEdgeError",
    "PartiallyDirectedCycleError", "ModelSpecError", "ClaimSyntaxError", "ClaimError",
]
