"""The grading engine: what a submission is graded against and how.

Pure data and numpy (``assignment``, ``assets``, ``scene``, ``intake``, ``metrics``, ``result``),
plus the GL side (``render``, ``grading``) that only sandbox workers import.
"""
