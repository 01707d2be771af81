"""The instructor's and maintainer's tools over the engine's public API: bulk grading, its run
model (``run``), report and feedback texts, LMS formats (``lms``), reference and calibration
checks, scaffolding."""
