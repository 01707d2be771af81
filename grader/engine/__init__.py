"""The grading engine: what a submission is graded against and how.

Pure data and numpy (``assignment``, ``assets``, ``scene``, ``intake``, ``metrics``,
``similarity``, ``findings``, ``pictures``, ``result``), plus the GL side (``render``, ``grading``,
``finder``) that only sandbox workers import.
"""
