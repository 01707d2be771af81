"""The instructor's and maintainer's tools over the engine's public API: bulk grading, its
report and feedback texts, LMS formats (``lms``), reference and calibration checks, scaffolding."""
