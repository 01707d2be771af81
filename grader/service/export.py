"""The service's grades for an export (``grader export moodle``): one
:class:`~grader.instructor.lms.servicegrades.ServiceGrade` per student of the roster and per
student with a submission or an override, from the standings that decide every grade the service
shows (:func:`grader.course.term.standings`: the counting submission, its late penalty, the
override), as grades.csv reads them."""

from __future__ import annotations

from grader.course.term import standings
from grader.engine.result import Result
from grader.instructor.lms.servicegrades import ServiceGrade
from grader.service.store import Store


def service_grades(store: Store, assignment: str, max_score: float) -> list[ServiceGrade]:
    """Every student's final grade in ``assignment`` with the counting submission's result and
    source (for the comment), in student id order."""
    users = {u.student_id: u for u in store.users("student")}
    got: dict[str, ServiceGrade] = {}
    for st in standings(store.course, assignment, store.for_assignment(assignment), max_score):
        user = users.get(st.student_id) or store.user(st.student_id)
        s = st.counting
        result = Result.model_validate_json(s.result_json) if s is not None and s.result_json else None
        got[st.student_id] = ServiceGrade(
            st.student_id, user.name if user else "", user.email if user else "", st.final_score, result,
            store.read_source(s.sha256) if s is not None else None, st.finals[s.id] if s is not None else None,
            st.override.reason if st.override is not None else None)
    for sid, user in users.items():  # the roster's students who submitted nothing
        got.setdefault(sid, ServiceGrade(sid, user.name, user.email, None))
    return [got[sid] for sid in sorted(got)]
