"""The instructor's tools: bulk grading, Moodle and Gradescope round trips (grader/instructor)."""
