"""What the instructor's pages show, as plain rows for their templates: the class table (one row
per student from :func:`grader.course.term.standings`, the one rule for which submission counts),
one student's every submission, the audit log in words, the LTI box's score posts, and the
schedule form read back as the changes it names (:func:`schedule_changes`).

Every time is shown in the course's zone (:func:`grader.course.clock.show`) and every word in the
page's language; nothing here decides a grade, it only shows what the course's rules decided.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
from zoneinfo import ZoneInfo

from grader import i18n
from grader.course import rules, wording
from grader.course.clock import as_utc, from_epoch, show
from grader.course.store import AuditEntry, audit_data, schedule_from_json
from grader.course.term import Standing
from grader.i18n import N_
from grader.service.store import Submission, User

# The words for values the forms and the audit log show (English shows the value itself).
WORDS = {v: v for v in (N_("hour"), N_("day"), N_("latest"), N_("best"), N_("schedule"), N_("extension"),
                        N_("override"), N_("regrade"), N_("pending"), N_("failed"))}


def word(value: str, lang: str | None) -> str:
    """A value of the data (``day``, ``override``, ``pending``) in the page's language."""
    return i18n.translator(lang)(WORDS[value]) if value in WORDS else value


def number(value: float | None) -> str:
    """A score as the pages print it (``95``, ``87.5``); empty for none."""
    return "" if value is None else f"{value:g}"


def late_text(seconds: int, lang: str | None) -> str:
    """How late, for a person (:mod:`grader.course.wording`); empty when on time."""
    return wording.duration(seconds).render(lang) if seconds > 0 else ""


def local_input(at: datetime | None, zone: str) -> str:
    """``at`` as an HTML ``datetime-local`` value in the course's zone (``2027-01-15T23:59``, with
    its seconds where it has any: ``23:59:59``); the form sends it back unchanged, and
    :func:`schedule_changes` keeps the stored time for a field sent back as it was shown."""
    if at is None:
        return ""
    local = as_utc(at).astimezone(ZoneInfo(zone))
    return f"{local:%Y-%m-%dT%H:%M:%S}" if local.second else f"{local:%Y-%m-%dT%H:%M}"


def _same_local(text: str, shown: str) -> bool:
    """Whether a ``datetime-local`` value says the same wall time as ``shown`` (a browser may
    drop ``:00`` seconds or add them)."""
    try:
        return datetime.fromisoformat(text.strip()) == datetime.fromisoformat(shown)
    except ValueError:
        return False


def schedule_changes(form: dict[str, str], current: rules.Schedule | None, zone: str) -> dict[str, str | None]:
    """What the schedule form changes, and only that: a field sent back as the page showed it
    keeps the stored value exactly (a due of 23:59:59, the second 01:30 of a day the clocks go
    back); an emptied time field removes the time. The door (:mod:`grader.course.changes`)
    checks what is left."""
    fields = schedule_fields(current, zone)
    values: dict[str, str | None] = {}
    for name in ("opens", "due", "close"):
        text = form.get(name, "").strip()
        if text == fields[name] or (text and fields[name] and _same_local(text, fields[name])):
            continue
        values[name] = text or None
    for name, default in (("late_penalty", "0"), ("late_floor", "0"), ("per", "day"), ("counts", "latest")):
        text = form.get(name, "").strip() or default
        if current is None or text != fields[name]:
            values[name] = text
    return values


def schedule_fields(schedule: rules.Schedule | None, zone: str) -> dict:
    """The schedule form's values: the current schedule, or the defaults without one."""
    s = schedule or rules.Schedule()
    return {"opens": local_input(s.opens, zone), "due": local_input(s.due, zone), "close": local_input(s.close, zone),
            "late_penalty": number(s.late_penalty), "late_floor": number(s.late_floor), "per": s.per, "counts": s.counts}


def describe_schedule(s: rules.Schedule | None, zone: str, lang: str | None) -> str:
    """A schedule in one line of the page's language: its times, its late policy and its rule."""
    _ = i18n.translator(lang)
    if s is None:
        return _(N_("no schedule: always open, nothing is late"))
    parts = [_(msgid) % {"time": show(at, zone)} for msgid, at in (
        (N_("opens %(time)s"), s.opens), (N_("due %(time)s"), s.due), (N_("closes %(time)s"), s.close)) if at]
    if s.late_penalty:
        parts.append(_(N_("%(pct)s%% per started %(per)s late, never below %(floor)s%%")) % {
            "pct": number(s.late_penalty), "per": word(s.per, lang), "floor": number(s.late_floor)})
    parts.append(_(N_("the latest submission before close counts")) if s.counts == "latest"
                 else _(N_("the best submission after penalties counts")))
    return " · ".join(parts)


def describe_extension(due: datetime, close: datetime | None, zone: str, lang: str | None) -> str:
    _ = i18n.translator(lang)
    text = _(N_("due %(time)s")) % {"time": show(due, zone)}
    return text + (" · " + _(N_("closes %(time)s")) % {"time": show(close, zone)} if close else "")


def _audit_value(what: str, value: str | None, zone: str, lang: str | None) -> str:
    """An audit entry's old or new value in words (the log keeps typed JSON per kind,
    :func:`grader.course.store.audit_data`, which reads an older version's values too); a value
    it cannot read is shown as it is."""
    if value is None:
        return "—"
    data = audit_data(what, value)
    try:
        if what == "schedule":
            return describe_schedule(schedule_from_json(value), zone, lang)
        if what == "extension":
            return describe_extension(from_epoch(data["due"]), from_epoch(data["close"]) if data.get("close") else None,
                                      zone, lang)
        if what == "regrade":
            return i18n.translator(lang)(N_("%(n)s submissions graded again")) % {"n": int(data["requeued"])}
        if what == "override":
            return f"{float(data['score']):g}"
    except (ValueError, KeyError, TypeError, IndexError, AttributeError, OverflowError):
        pass
    return value


def audit_rows(entries: Iterable[AuditEntry], zone: str, lang: str | None) -> list[dict]:
    """The audit log, newest first, each change in words."""
    return [{"when": show(e.at, zone), "who": e.who, "what": word(e.what, lang), "student_id": e.student_id or "",
             "old": _audit_value(e.what, e.old, zone, lang), "new": _audit_value(e.what, e.new, zone, lang),
             "reason": e.reason} for e in reversed(list(entries))]


def _sub_cell(sub: Submission | None, zone: str) -> dict | None:
    if sub is None:
        return None
    return {"id": sub.id, "when": show(from_epoch(sub.created_at), zone), "status": sub.status or sub.state,
            "filename": sub.filename, "score": number(sub.score)}


def class_row(st: Standing | None, user: User | None, zone: str, lang: str | None, reason: str = "") -> dict:
    """One student's row of the class table: how many submissions, the latest and the counting
    one, the counting one's lateness, penalty and final score, their best, override and extension."""
    latest = st.latest if st else None
    counting = st.counting if st else None
    final = st.finals[counting.id] if st and counting else None
    ext, override = (st.extension, st.override) if st else (None, None)
    return {"student_id": st.student_id if st else user.student_id,  # type: ignore[union-attr]
            "name": (user.name if user else "") or (latest.name if latest else ""),
            "count": len(st.submissions) if st else 0,
            "latest": _sub_cell(latest, zone), "counting": _sub_cell(counting, zone),
            "late_seconds": final.late_seconds if final else 0, "late": late_text(final.late_seconds, lang) if final else "",
            "penalty": number(final.penalty_points) if final and final.penalty_points else "",
            "final": number(st.final_score) if st else "", "best": number(st.best) if st else "",
            "override": {"score": number(override.score), "reason": override.reason} if override else None,
            "extension": describe_extension(ext.due, ext.close, zone, lang) if ext else "",
            "extension_reason": reason if ext else ""}


def class_rows(standings: list[Standing], students: list[User], zone: str, lang: str | None,
               reasons: dict[str, str] | None = None) -> list[dict]:
    """Every student of the roster and everyone who submitted, by student id (``reasons``: each
    extension's reason, by student)."""
    accounts = {u.student_id: u for u in students}
    by_id: dict[str, Standing | None] = {sid: None for sid in accounts}
    by_id.update({st.student_id: st for st in standings})
    return [class_row(by_id[sid], accounts.get(sid), zone, lang, (reasons or {}).get(sid, "")) for sid in sorted(by_id)]


def submission_rows(st: Standing, zone: str, lang: str | None) -> list[dict]:
    """Every submission of one student, oldest first and numbered, each with its own lateness,
    penalty and final score, the one that counts marked."""
    rows = []
    for n, sub in enumerate(st.submissions, 1):
        f = st.finals[sub.id]
        rows.append({**_sub_cell(sub, zone), "n": n, "state": sub.state,  # type: ignore[dict-item]
                     "late_seconds": f.late_seconds, "late": late_text(f.late_seconds, lang),
                     "penalty": number(f.penalty_points) if f.penalty_points else "", "final": number(f.final_score),
                     "counts": sub.id == st.counting_id})
    return rows


def lti_rows(posts: list[dict], lang: str | None) -> list[dict]:
    """The LTI box's pending and failed score posts, with their state and next try in words."""
    _ = i18n.translator(lang)
    rows = []
    for p in posts:
        wait = p.get("wait_s")
        nxt = "" if p["state"] != "pending" or wait is None else (
            _(N_("now")) if wait < 1 else _(N_("in %(s)s s")) % {"s": f"{wait:.0f}"})
        rows.append({**p, "state_text": word(p["state"], lang), "next": nxt})
    return rows
