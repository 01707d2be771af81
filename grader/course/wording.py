"""How the course's rules are said to people, in any language: how late a submission was. One
wording for the student page, the instructor pages and the offline (Moodle) feedback, so that a
student reads the same lateness everywhere."""

from __future__ import annotations

from grader.i18n import N_, Text


def duration(seconds: int) -> Text:
    """A lateness as a person says it, exact to the second below an hour: ``2 d 3 h``,
    ``5 h 10 min``, ``4 min 2 s`` (whole units, never rounded up past the truth), and no empty
    unit: ``34 s``, not ``0 min 34 s``; ``1 d``, not ``1 d 0 h``; ``31 min``, not ``31 min 0 s``
    (a Moodle time is to the minute: docs/GLOSSARY.md)."""
    days, rest = divmod(max(int(seconds), 0), 86400)
    hours, rest = divmod(rest, 3600)
    minutes, secs = divmod(rest, 60)
    if days:
        return Text(N_("%(d)s d %(h)s h"), {"d": days, "h": hours}) if hours else Text(N_("%(d)s d"), {"d": days})
    if hours:
        return Text(N_("%(h)s h %(m)s min"), {"h": hours, "m": minutes}) if minutes else Text(N_("%(h)s h"), {"h": hours})
    if minutes:
        return Text(N_("%(m)s min %(s)s s"), {"m": minutes, "s": secs}) if secs else Text(N_("%(m)s min"), {"m": minutes})
    return Text(N_("%(s)s s"), {"s": secs})


def late(seconds: int) -> Text:
    """``2 d 3 h late``."""
    return Text(N_("%(duration)s late"), {"duration": duration(seconds)})
