"""The course term: rules, the one door for changes, the course's settings (grader/course)."""
