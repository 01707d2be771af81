"""``grader lti ...``: register an LMS, show what to paste into it, allow instructors, choose the
score policy (:mod:`grader.service.lti.config` and the store; docs/LTI.md)."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.markup import escape

from grader.cli.common import DataOpt, console, err, settings, usage_error
from grader.engine import assignment as assignment_mod
from grader.service.lti.config import Platform, add_platform, load_platforms, public_jwk, tool_keys
from grader.service.store import Store

app = typer.Typer()
lti_app = typer.Typer(help="LTI 1.3: launches from Moodle/Canvas/Blackboard, scores back to their gradebook (docs/LTI.md).",
                      no_args_is_help=True)
app.add_typer(lti_app, name="lti")


@lti_app.command("add-platform")
def lti_add_platform(issuer: Annotated[str, typer.Option("--issuer", help="the LMS's issuer (Moodle: Platform ID)")],
                     client_id: Annotated[str, typer.Option("--client-id", help="the client id the LMS gave this tool")],
                     deployment_id: Annotated[list[str], typer.Option("--deployment-id", help="a deployment id (repeatable)")],
                     auth_url: Annotated[str, typer.Option("--auth-url", help="OIDC authentication request URL")],
                     token_url: Annotated[str, typer.Option("--token-url", help="OAuth2 access token URL")],
                     jwks_url: Annotated[str, typer.Option("--jwks-url", help="the LMS's public keyset URL")],
                     audience: Annotated[str, typer.Option("--audience", help="the token URL's audience, if not the token URL")] = "",
                     data: DataOpt = None) -> None:
    """Register an LMS (a platform) in the data directory; again with the same issuer and client
    id, it updates the URLs and adds the deployment ids."""
    s = settings(data_dir=data)
    for label, url in (("--issuer", issuer), ("--auth-url", auth_url), ("--token-url", token_url), ("--jwks-url", jwks_url)):
        if not url.startswith(("https://", "http://")):
            raise usage_error(f"{label} must be an http(s) URL, not {url!r}")
    tool_keys(s.data_dir)  # the tool's key pair exists from here on
    platform, created = add_platform(s.data_dir, Platform(
        issuer=issuer, client_id=client_id,
        auth_url=auth_url, token_url=token_url, jwks_url=jwks_url, deployment_ids=list(deployment_id), audience=audience))
    console.print(f"{'registered' if created else 'updated'} {escape(platform.issuer)} (client id "
                  f"{escape(platform.client_id)}, deployments {', '.join(platform.deployment_ids)}); "
                  f"`grader lti show` prints what to paste into the LMS")


@lti_app.command("show")
def lti_show(url: Annotated[str | None, typer.Option("--url", help="the grader's public URL (default: $GRADER_PUBLIC_URL)")] = None,
             data: DataOpt = None) -> None:
    """The tool's URLs and public key to paste into the LMS (Moodle: Site administration ->
    Plugins -> External tool -> Manage tools), and the registered platforms."""
    s = settings(data_dir=data, public_url=url)
    base = (s.public_url or "http://127.0.0.1:8000").rstrip("/")
    _, public_pem = tool_keys(s.data_dir)
    if not s.public_url:
        err.print("[yellow]note:[/yellow] no --url or GRADER_PUBLIC_URL: showing http://127.0.0.1:8000; the LMS needs "
                  "the address its users' browsers reach (HTTPS)")
    rows = [("Tool URL", f"{base}/lti/launch"), ("Initiate login URL", f"{base}/lti/login"),
            ("Redirection URI(s)", f"{base}/lti/launch"), ("Public key type", "Keyset URL"),
            ("Public keyset", f"{base}/lti/jwks.json"), ("Content Selection URL (deep linking)", f"{base}/lti/launch")]
    for label, value in rows:
        print(f"{label}: {value}")
    print(f"Key id (kid): {public_jwk(public_pem)['kid']}")
    print("Public key (PEM, for an LMS that wants the key itself):")
    print(public_pem.rstrip())
    platforms = load_platforms(s.data_dir)
    print(f"Registered platforms: {len(platforms)}")
    for p in platforms:
        print(json.dumps({"issuer": p.issuer, "client_id": p.client_id, "deployment_ids": p.deployment_ids,
                          "auth_url": p.auth_url, "token_url": p.token_url, "jwks_url": p.jwks_url}))
    store = Store(s.data_dir)
    pending = store.lti_open_scores()
    if pending:
        print(f"Score posts the LMS does not have yet: {len(pending)} "
              f"({sum(p.state == 'failed' for p in pending)} failed); see the instructor page")
    store.close()


@lti_app.command("allow-instructor")
def lti_allow_instructor(issuer: Annotated[str, typer.Option("--issuer", help="the LMS's issuer (as in add-platform)")],
                         sub: Annotated[str, typer.Option("--sub", help="the LMS user's id there (the id_token's sub)")],
                         data: DataOpt = None) -> None:
    """Let one LMS user become an instructor of this grader (the class page, every student's
    submissions) when they launch with the Instructor role. No LTI launch grants it otherwise:
    an Instructor or TeachingAssistant of any course on the LMS is a student here until allowed."""
    store = Store(settings(data_dir=data).data_dir)
    added = store.lti_allow_instructor(issuer, sub)
    user = store.lti_user(issuer, sub)
    store.close()
    console.print(f"{escape(issuer)} {escape(sub)}: {'allowed' if added else 'already allowed'} to be an instructor "
                  f"(from their next Instructor launch{'; now ' + escape(user.student_id) + ' is ' + user.role if user else ''})")


@lti_app.command("score-policy")
def lti_score_policy(assignment: Annotated[str, typer.Argument(help="assignment name")],
                     policy: Annotated[str, typer.Argument(help="latest or best")], data: DataOpt = None) -> None:
    """Which of a student's scores goes to the LMS for an assignment: the latest graded one
    (default) or the best (the instructor page has the same setting)."""
    if policy not in ("latest", "best"):
        raise usage_error("the policy is latest or best")
    if assignment not in assignment_mod.available():
        raise usage_error(f"no assignment {escape(assignment)!r}")
    store = Store(settings(data_dir=data).data_dir)
    store.set_lti_policy(assignment, policy)
    store.close()
    console.print(f"{assignment}: the {policy} score goes to the LMS (a running service queues changed scores at its next "
                  "start, or when the instructor page sets it)")
