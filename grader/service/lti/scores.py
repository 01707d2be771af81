"""Scores back to the LMS's gradebook (LTI Assignment and Grade Services).

When a submission is graded, the score that counts for its student and assignment (the latest
graded submission, or the best: a per-assignment setting, ``latest`` by default) is queued for
the line item of every resource link the student launched that assignment from, and a poster
thread sends it with pylti1p3's AGS client: ``scoreGiven``, ``scoreMaximum``, ``activityProgress:
Submitted``, ``gradingProgress: FullyGraded``, a timestamp and the result's summary as the comment.

The queue is a table (``lti_scores``), so nothing is lost to a stop or a crash: a post that
failed is tried again after ``GRADER_LTI_RETRY`` seconds (10, 60, 300, then every 1800); at
start-up every pending post is tried at once and every link is compared with what was last
queued for it, so a score graded just before a crash is queued then. A newer score replaces a pending one (the LMS gets the newest, once). An
answer that retrying cannot change (400, 403, 404, 409, 422: the line item is gone, the platform
refuses the score; a platform no longer registered) marks the post failed, shown on the
instructor page with the platform's words, where it can be sent again.

The platform's bearer token goes only to the platform: a line item URL (the launch's AGS claim,
and every URL followed from the platform's answers) must be https (http only on a loopback host)
on the origin (scheme, host and port) of the platform's registered token URL or issuer, read as
requests sends it (requests prepares the URL, urllib3 splits it and opens the connection); a URL
with a backslash, user info, a space or control character or a percent-encoded host, or one that
urllib.parse reads as another origin than urllib3 does, is refused outright. A launch naming
another is not recorded for scores, and a post to one is refused (marked failed, nothing sent). A
redirect in the platform's answer is followed only within the origin it answers for.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from urllib.parse import urljoin, urlsplit

import requests
from pylti1p3.assignments_grades import AssignmentsGradesService
from pylti1p3.exception import LtiException, LtiServiceException
from pylti1p3.grade import Grade
from pylti1p3.lineitem import LineItem
from pylti1p3.service_connector import ServiceConnector
from urllib3.exceptions import LocationParseError
from urllib3.util import parse_url

from grader.course import wording
from grader.course.term import standing
from grader.engine import assignment as assignment_mod
from grader.engine.result import Result, status_words
from grader.i18n import N_, Text
from grader.service.lti.config import ToolConf
from grader.service.lti.launch import TimeoutSession, http_session
from grader.service.lti.store import LtiLink, ScorePost
from grader.service.store import Store, Submission
from grader.settings import Settings

log = logging.getLogger("grader.service.lti")

PERMANENT = {400, 403, 404, 405, 409, 410, 413, 415, 422}  # HTTP answers a retry would get again
CONNECTOR_TTL_S = 1800  # access tokens are cached with their connector for half of their usual hour
COMMENT_MAX = 1000
ERROR_TEXT_MAX = 300  # of the platform's answer, in the instructor page's error
LOOPBACK = {"127.0.0.1", "::1", "localhost"}  # where http is allowed (a platform on the same machine, the tests)
DEFAULT_PORTS = {"http": 80, "https": 443}
NOT_SENT = "its access token is not sent there"


class Permanent(Exception):
    """A post that no retry can make succeed."""


def ags_timestamp(submitted_at: float, last: ScorePost | None) -> str:
    """The AGS ``timestamp`` of a score: the time of the submission that earned it, except where
    the link's last post already carried that time or a later one (an override, a schedule
    change or a regrade of the same submission; under ``best``, an older submission counting
    again): then one second after it. Moodle refuses (409) a score whose timestamp is not after
    the grade's (mod/lti/service/gradebookservices/classes/local/resources/scores.php,
    ``Refusing score with an earlier timestamp``, compared in whole seconds)."""
    at = datetime.fromtimestamp(submitted_at, UTC).replace(microsecond=0)
    if last is not None:
        before = datetime.fromisoformat(last.timestamp).replace(microsecond=0)
        if at <= before:
            at = before + timedelta(seconds=1)
    return at.isoformat(timespec="milliseconds")


def comment_for(sub: Submission, lang: str | None = None) -> tuple[float, str]:
    """(scoreMaximum, comment) of a finished submission: the result's summary line, then what
    its findings say (a known mistake, what the shader was measured to compute), one a line, in
    the course's language ``lang`` (None: English), as the gradebook shows a student."""
    try:
        r = Result.model_validate_json(sub.result_json or "").localized(lang)
    except ValueError:
        return 100.0, ""
    status = r.status.value
    lines = [r.message if status == "graded" else f"{status_words(status, lang)}: {r.message}"]
    lines += [f.message for f in r.findings if f.message]
    return r.max_score, "\n".join(lines)[:COMMENT_MAX]


def _surprise(url: str) -> str:
    """What in ``url`` URL parsers may read differently ("" when nothing): the WHATWG parser (and
    urllib3) reads a backslash as a slash, urllib.parse does not; user info, spaces, control
    characters and percent-encoded host names are never in a platform's service URL."""
    if "\\" in url:
        return "a backslash"
    if any(ord(ch) <= 0x20 or ord(ch) == 0x7F for ch in url):
        return "a space or control character"
    try:
        split, parsed = urlsplit(url), parse_url(url)
        split_port = split.port
    except (ValueError, LocationParseError):
        return "an authority that is not valid"
    if "@" in split.netloc or parsed.auth is not None:
        return "user info (name@host)"
    if "%" in split.netloc or "%" in (parsed.host or ""):
        return "a percent-encoded host"
    if ((split.scheme or "").lower(), (split.hostname or "").lower(), split_port) != \
            ((parsed.scheme or "").lower(), (parsed.host or "").lower().strip("[]"), parsed.port):
        return "parts that urllib.parse and urllib3 read as different origins"
    return ""


def url_origin(url: str) -> tuple[str, str, int] | None:
    """(scheme, host, port) where requests sends ``url``: the URL as requests prepares it (IDNA,
    quoting), split by urllib3, whose parser opens the connection. None when it is no http(s) URL
    with a host."""
    try:
        prepared = requests.PreparedRequest()
        prepared.prepare_url(url, None)
        p = parse_url(prepared.url or "")
    except (requests.RequestException, LocationParseError, ValueError):
        return None
    scheme, host = (p.scheme or "").lower(), (p.host or "").lower().strip("[]")
    if scheme not in DEFAULT_PORTS or not host:
        return None
    return scheme, host, p.port or DEFAULT_PORTS[scheme]


def _origin_text(origin: tuple[str, str, int]) -> str:
    scheme, host, port = origin
    host = f"[{host}]" if ":" in host else host
    return f"{scheme}://{host}" + ("" if DEFAULT_PORTS[scheme] == port else f":{port}")


def ags_url_refusal(url: str, token_url: str, issuer: str) -> str | None:
    """Why the platform's bearer token may not be sent to ``url`` (None: it may): a URL parsers
    may read differently (:func:`_surprise`), not https (http only on a loopback host), or not on
    the origin of the platform's token URL or issuer, each read as requests sends it."""
    shown = repr(str(url)[:200])
    surprise = _surprise(url) if isinstance(url, str) else "no text"
    if surprise:
        return f"the AGS URL {shown} has {surprise}: {NOT_SENT}"
    origin = url_origin(url)
    if origin is None:
        return f"the AGS URL {shown} is not an http(s) URL with a host: {NOT_SENT}"
    scheme, host, _ = origin
    if not (scheme == "https" or host in LOOPBACK):
        return f"the AGS URL {shown} is not an https URL (http is allowed only on a loopback host): {NOT_SENT}"
    allowed = {o for o in (url_origin(u) for u in (token_url, issuer) if u and not _surprise(u)) if o}
    if origin not in allowed:
        return (f"the AGS URL {shown} is not on the platform's host (its origin: scheme, host and port; "
                f"{', '.join(sorted(map(_origin_text, allowed))) or 'none'}): {NOT_SENT}")
    return None


class GuardedSession(TimeoutSession):
    """The score poster's requests session: a redirect in the platform's answer is followed only
    within the origin of the request it answers. (requests follows one anywhere: it drops the
    Authorization header when the host or port changes, but the score and the student's LMS id
    would still go there.) Another origin, or a Location parsers may read differently, fails the
    post for good."""

    def get_redirect_target(self, resp):  # type: ignore[override]
        target = super().get_redirect_target(resp)
        if target is not None:
            to = urljoin(resp.url, target)
            if _surprise(to) or url_origin(to) is None or url_origin(to) != url_origin(resp.url):
                raise Permanent(f"the platform's answer redirects to {to[:200]!r}, not on the origin of "
                                f"{resp.url[:200]!r}: not followed ({NOT_SENT})")
        return target


class GuardedConnector(ServiceConnector):
    """pylti1p3's service connector that sends the access token only to the platform's host: every
    AGS request (the line item, the line items and their next pages, the item found there) is checked."""

    def make_service_request(self, scopes, url, *args, **kwargs):  # type: ignore[override]
        reason = ags_url_refusal(url, self._registration.get_auth_token_url() or "",
                                 self._registration.get_issuer() or "")
        if reason is not None:
            raise Permanent(reason)
        return super().make_service_request(scopes, url, *args, **kwargs)


def line_item_tag(assignment: str) -> str:
    return f"glsl-grader:{assignment}"


class ScorePoster:
    def __init__(self, settings: Settings, store: Store, conf: Callable[[], ToolConf]):
        self.settings = settings
        self.store = store
        self._conf = conf
        self._http = http_session(GuardedSession)
        self._connectors: dict[tuple[str, str], tuple[float, ServiceConnector]] = {}
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._dirty = True  # compare every link with its last post (at start, and after a failed queueing)
        self._thread: threading.Thread | None = None

    # --- life cycle ----------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="grader-lti-scores", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=15)

    def _audit_mark(self) -> int:
        try:
            return self.store.audit_mark()
        except Exception:
            log.exception("could not read the course's audit log")
            return -1

    def wake(self) -> None:
        self._wake.set()

    # --- queueing (any thread) -----------------------------------------------------------------

    def submission_finished(self, sid: str) -> None:
        """The dispatcher's hook: queue the score that now counts for the submission's links.
        Never raises (grading must not wait for or fail with the LMS)."""
        try:
            sub = self.store.get(sid)
            if sub is None:
                return
            queued = sum(self.queue_link(link) for link in self.store.lti_links(sub.user_id, sub.assignment))
        except Exception:
            log.exception("could not queue the LMS score of %s; it is queued at the next check", sid)
            self._dirty = True
            queued = 0
        if queued:
            self.wake()

    def queue_link(self, link: LtiLink) -> bool:
        """Queue the score that counts for ``link`` unless it is what was queued last. True if queued.
        Not while the student has a submission of it still queued or being graded: which one
        counts is known only when all are (a class regrade, or uploads in quick succession, would
        otherwise send a score that the next grading replaces: under ``best``, the newest
        regraded first; under ``latest``, an older one finishing first). The last to finish
        queues it."""
        if self.store.has_unfinished(link.user_id, link.assignment):
            return False
        user = self.store.user_by_id(link.user_id)
        subs = self.store.for_user(user, link.assignment, limit=1_000_000) if user is not None else []
        if user is None:
            return False
        if not subs:
            return self._queue_override(link, user.student_id)
        max_score = next((comment_for(s)[0] for s in subs if s.result_json), 100.0)
        st = standing(self.store.course, user.student_id, link.assignment, subs, max_score)
        sub, score = st.counting, st.final_score
        if sub is None or score is None:
            return False
        last = self.store.lti_last_score(link.id)
        if last is not None and last.submission_id == sub.id and last.score_given == score:
            return False
        lang = self.settings.language
        maximum, comment = comment_for(sub, lang)
        final = st.finals[sub.id]
        if st.override is not None:
            comment = Text(N_("set by your instructor: %(reason)s"), {"reason": st.override.reason}).render(lang)[:COMMENT_MAX]
        elif final.penalty_points:
            comment = Text(N_("%(comment)s (%(late)s: %(points)s points off)"), {
                "comment": comment, "late": wording.late(final.late_seconds),
                "points": f"{final.penalty_points:g}"}).render(lang)[:COMMENT_MAX]
        self.store.lti_queue_score(link.id, sub.id, score, maximum, comment, ags_timestamp(sub.created_at, last))
        return True

    def _queue_override(self, link: LtiLink, student_id: str) -> bool:
        """A student with an override and no submission (an oral exam): the override is their
        grade in the gradebook too, stamped with the time it is queued."""
        o = self.store.override(student_id, link.assignment)
        last = self.store.lti_last_score(link.id)
        if o is None or (last is not None and last.submission_id == "" and last.score_given == o.score):
            return False
        try:
            maximum = assignment_mod.load(link.assignment).spec.assignment.max_score
        except Exception:  # its spec does not load: the gradebook waits for it
            return False
        comment = Text(N_("set by your instructor: %(reason)s"), {"reason": o.reason}).render(self.settings.language)
        self.store.lti_queue_score(link.id, "", o.score, maximum, comment[:COMMENT_MAX],
                                   ags_timestamp(self.store.clock.now().timestamp(), last))
        return True

    def queue_assignment(self, assignment: str | None = None) -> int:
        """Compare every link (of one assignment) with its last post: after a policy change, at start."""
        n = sum(self.queue_link(link) for link in self.store.lti_links(assignment=assignment))
        if n:
            self.wake()
        return n

    # --- posting (the poster thread) -----------------------------------------------------------

    def _run(self) -> None:
        try:  # a start is a natural time to try again: the LMS may be back
            self.store.lti_due_now()
        except Exception:
            log.exception("could not make the pending LMS score posts due")
        seen = self._audit_mark()
        while not self._stop.is_set():
            mark = self._audit_mark()
            if mark != seen:  # a schedule, extension or override changed (maybe from the CLI)
                seen, self._dirty = mark, True
            if self._dirty:
                try:
                    self._dirty = False
                    self.queue_assignment()
                except Exception:
                    self._dirty = True
                    log.exception("could not compare the LMS links with their last scores")
            try:
                due = self.store.lti_due_scores()
                for post in due:
                    if self._stop.is_set():
                        return
                    self._try(post)
                nxt = self.store.lti_next_due()
            except Exception:
                log.exception("the LMS score queue could not be read or updated; trying again in 5 s")
                self._stop.wait(5)
                continue
            if due:
                continue  # more may be due (a newer score that replaced one being sent)
            idle = self.settings.course_poll_s
            wait = idle if nxt is None else min(max(nxt - time.time(), 0.05), idle)
            self._wake.wait(wait)
            self._wake.clear()

    def _try(self, post: ScorePost) -> None:
        error, permanent = None, False
        try:
            self.post(post)
        except Permanent as exc:
            error, permanent = str(exc), True
        except LtiServiceException as exc:
            code = getattr(exc.response, "status_code", 0)
            text = str(getattr(exc.response, "text", "") or "")
            error = f"HTTP {code} from {getattr(exc.response, 'url', '')}: {text[:ERROR_TEXT_MAX]}"[:1000]
            permanent = code in PERMANENT
        except LtiException as exc:  # e.g. the launch granted no score scope
            error, permanent = str(exc), True
        except Exception as exc:  # the network, the platform's 5xx, a timeout: later
            error = f"{type(exc).__name__}: {exc}"
        if error is not None:  # its access token may be what failed (expired, or the platform's keys changed)
            self._connectors.pop((post.iss, post.client_id), None)
        delays = self.settings.lti_retry_s
        retry_at = None if error is None or permanent else time.time() + delays[min(post.attempts, len(delays) - 1)]
        current = self.store.lti_score_done(post, error=error, retry_at=retry_at)
        if error is None:
            log.info("score %g/%g of %s for %s sent to %s", post.score_given, post.score_maximum, post.student_id,
                     post.assignment, post.lineitem or post.lineitems)
        else:
            log.warning("score of %s for %s not sent to %s (%s): %s", post.student_id, post.assignment, post.iss,
                        "failed" if permanent else "will retry", error)
        if not current:
            log.info("a newer score replaced the one just tried for %s; it is sent next", post.student_id)

    def _connector(self, post: ScorePost) -> ServiceConnector:
        key = (post.iss, post.client_id)
        hit = self._connectors.get(key)
        if hit is not None and time.monotonic() - hit[0] < CONNECTOR_TTL_S:
            return hit[1]
        reg = self._conf().find_registration_by_params(post.iss, post.client_id)
        if reg is None:
            raise Permanent(f"the platform {post.iss} (client id {post.client_id}) is no longer registered")
        connector = GuardedConnector(reg, self._http)
        self._connectors[key] = (time.monotonic(), connector)
        return connector

    def post(self, post: ScorePost) -> None:
        """One try at sending ``post`` (raises on failure)."""
        connector = self._connector(post)
        reg = connector._registration
        for url in (post.lineitem, post.lineitems):
            reason = url and ags_url_refusal(url, reg.get_auth_token_url() or "", reg.get_issuer() or "")
            if reason:
                raise Permanent(reason)
        ags = AssignmentsGradesService(connector, {  # type: ignore[arg-type]
            "scope": post.scopes.split(), **({"lineitem": post.lineitem} if post.lineitem else {}),
            **({"lineitems": post.lineitems} if post.lineitems else {})})
        grade = (Grade().set_score_given(post.score_given).set_score_maximum(post.score_maximum)
                 .set_activity_progress("Submitted").set_grading_progress("FullyGraded")
                 .set_timestamp(post.timestamp).set_user_id(post.sub).set_comment(post.comment))
        if post.lineitem:
            ags.put_grade(grade)
        elif post.lineitems:  # a link without a line item: find ours by its tag, or make it
            item = (LineItem().set_tag(line_item_tag(post.assignment)).set_resource_id(post.assignment)
                    .set_label(post.assignment).set_score_maximum(post.score_maximum))
            ags.put_grade(grade, item)
        else:
            raise Permanent("the launch named no line item for scores")


def open_posts(store: Store, assignment: str) -> list[dict]:
    """The instructor page's rows: score posts the LMS does not have yet."""
    rows = []
    for p in store.lti_open_scores(assignment):
        wait = max(p.next_try_at - time.time(), 0)
        rows.append({"student_id": p.student_id, "name": p.name, "score": f"{p.score_given:g} / {p.score_maximum:g}",
                     "state": p.state, "attempts": p.attempts, "error": p.last_error or "",
                     "next": "" if p.state != "pending" else ("now" if wait < 1 else f"in {wait:.0f} s"),
                     "platform": p.iss, "wait_s": wait})
    return rows
