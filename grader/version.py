"""The grader's version, a leaf every room may import: each result records it (beside the
texture set that graded it), so that a class graded by two versions can be told apart."""

__version__ = "0.1.0"
