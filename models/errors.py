"""Typed errors of the graph core; each message names the offending thing."""

from __future__ import annotations

__all__ = [
    "GraphError",
    "UnknownNodeError",
    "OverlappingSetsError",
    "SelfLoopError",
    "ConflictingEdgeError",
    "PartiallyDirectedCycleError",
    "ModelSpecError",
    "FamilyError",
    "ClaimSyntaxError",
    "ClaimError",
]


class GraphError(ValueError):
    """Base class of every error raised by the graph core."""


class UnknownNodeError(GraphError, KeyError):
    """A node (or model variable) that the graph does not have."""

    def __init__(self, message: str, nodes: tuple = ()):
        super().__init__(message)
        self.nodes = tuple(nodes)

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class OverlappingSetsError(GraphError):
    """The sets of an independence query share nodes."""


class SelfLoopError(GraphError):
    """An edge from a node to itself."""


class ConflictingEdgeError(GraphError):
    """The same pair of nodes given both a directed and an undirected edge."""


class PartiallyDirectedCycleError(GraphError):
    """A cycle with at least one arrow, all arrows pointing the same way round."""

    def __init__(self, message: str, cycle: tuple[str, ...] = ()):
        super().__init__(message)
        self.cycle = cycle


class ModelSpecError(GraphError):
    """A malformed DBN declaration (edge template, plate, role, cluster)."""


class FamilyError(ModelSpecError):
    """A density attached to a family (or a potential to a line) that the graph does not have,
    or that is malformed; the message names the family."""


class ClaimError(GraphError):
    """A claim that parses but cannot be checked as written."""


class ClaimSyntaxError(GraphError):
    """A malformed claim or edge template; the message points at the character."""

    def __init__(self, message: str, text: str, position: int):
        self.reason = message
        self.text = text
        self.position = position
        caret = " " * position + "^"
        super().__init__(f"{message} at position {position}:\n  {text}\n  {caret}")
