"""The sandbox: worker processes, budgets, the pool and Celery (grader/sandbox)."""
