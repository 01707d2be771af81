"""A real LTI 1.3 platform (the LMS) for the tests: lti1p3platform's platform classes behind a small
FastAPI app, served by uvicorn in a thread on 127.0.0.1 with RSA keys of its own.

Its address is ``http://localhost:PORT`` while the grader's is ``http://127.0.0.1:PORT``: two
different sites, so the browser treats the launch as the cross-site form post it is in a real
LMS (SameSite rules apply), and both are loopback, which browsers count as secure (``Secure``
cookies are kept over plain http there).

What it does, as Moodle would:

``GET /course/{link}?user=NAME[&mode=M]``  a user clicks the activity: OIDC login initiation at
                                           the tool (``link`` "deep-link" starts deep linking)
``GET /auth``                              the OIDC authentication request: checks the tool's
                                           preflight, signs the id_token, auto-posts it to the tool
``POST /deep-link/return``                 the tool's deep-linking response, verified with the
                                           tool's JWKS; its item becomes the resource link "rl-1"
``POST /token``                            client-credentials grant (the tool's signed assertion)
``POST /ags/lineitems/{id}/scores``        AGS scores, bearer token checked; kept in ``scores``
``GET /replay``                            the last launch form again (same id_token and state)
``GET /frame/{link}?user=NAME``             a course page with the activity in an iframe

``mode`` makes the next id_token wrong in one way, for the negative tests: ``forged`` (signed by
another key under the platform's kid), ``audience`` (for another client id), ``expired``,
``future`` (issued 10 minutes from now), ``deployment`` (an unregistered deployment id),
``issuer`` (another issuer). ``LMS.next_claims`` replaces claims of the next id_token (its values
as they are, of any JSON type: the malformed-claim tests), signed with the platform's own key.
"""

from __future__ import annotations

import html
import json
import threading
import time
from typing import Any
from urllib.parse import quote

import uvicorn
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response
from lti1p3platform.framework.fastapi.oidc_login import FastAPIOIDCLogin
from lti1p3platform.ltiplatform import LTI1P3PlatformConfAbstract
from lti1p3platform.message_launch import LTIAdvantageMessageLaunchAbstract
from lti1p3platform.registration import Registration
from lti1p3platform.request import Request as PlatformRequestBase
from lti1p3platform.score import UpdateScoreStatus
from lti1p3platform.service_connector import AssignmentsGradesService

from .service_helpers import free_port

LEARNER = "http://purl.imsglobal.org/vocab/lis/v2/membership#Learner"
INSTRUCTOR = "http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor"
USERS = {  # login hint -> (sub, name, email, roles, institution person id)
    "alice": ("u-alice-7f3", "Alice Liddell", "alice@example.edu", [LEARNER], "s1001"),
    "bob": ("u-bob-91c", "Bob Builder", "bob@example.edu", [LEARNER], "s1002"),
    "mallory": ("u-mallory-666", "Mallory Forger", "mallory@example.edu", [LEARNER], "s6666"),
    "eve": ("u-eve-e5e", "Eve Eavesdropper", "eve@example.edu", [LEARNER], "s5555"),
    "teacher": ("u-teacher-001", "Tess Teacher", "tess@example.edu", [INSTRUCTOR], "t0001"),
}


def _key_pair() -> tuple[str, str]:
    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    private = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption()).decode()
    public = key.public_key().public_bytes(serialization.Encoding.PEM,
                                           serialization.PublicFormat.SubjectPublicKeyInfo).decode()
    return private, public


class PlatformRequest(PlatformRequestBase):
    """lti1p3platform's request over what the FastAPI handler read."""

    def build_metadata(self, request: dict) -> dict:
        return request


class PlatformConf(LTI1P3PlatformConfAbstract):
    def init_platform_config(self, **kwargs: Any) -> None:
        self.lms: LMS = kwargs["lms"]

    def get_registration_by_params(self, **kwargs: Any) -> Registration:
        return self.lms.registration()


class Login(FastAPIOIDCLogin):
    def set_lti_message_hint(self, **kwargs: Any) -> None:
        self._lti_message_hint = kwargs["hint"]


class Launch(LTIAdvantageMessageLaunchAbstract):
    """The id_token for the user and resource link the preflight names (login_hint, lti_message_hint)."""

    lms: LMS
    query: dict

    def get_preflight_response(self) -> dict:
        return self.query

    def prepare_launch(self, preflight_response: dict) -> None:
        hint = json.loads(preflight_response["lti_message_hint"])
        self.hint = hint
        sub, name, email, roles, person = USERS[preflight_response["login_hint"]]
        self.set_user_data(sub, roles, full_name=name, email_address=email)
        self.set_extra_claims({"https://purl.imsglobal.org/spec/lti/claim/lis": {"person_sourcedid": person}})
        self.set_launch_context_claim("course-42", context_title="Game Graphics 2025", context_label="GG25")
        if hint["link"] == "deep-link":
            self.set_dl(f"{self.lms.url}/deep-link/return", title="Add a shader assignment",
                        accept_types={"ltiResourceLink"}, extra_data={"opaque": "dl-123"})
            return
        link = self.lms.links[hint["link"]]
        self.set_resource_link_claim(hint["link"], title=link.get("title"))
        self.set_launch_presentation_claim(document_target="window")
        if link.get("custom"):
            self.set_custom_parameters_claim(link["custom"])
        self.set_ags(lineitems_url=f"{self.lms.url}/ags/lineitems",
                     lineitem_url=link["lineitem"] if "://" in link["lineitem"]  # a whole URL: as it is
                     else f"{self.lms.url}/ags/lineitems/{link['lineitem']}",
                     allow_creating_lineitems=True, results_service_enabled=True, scores_service_enabled=True)

    def generate_launch_request(self) -> dict:
        # the base classes build the message (as their generate_launch_request does); it is signed
        # here, rightly or (mode) wrongly
        if self._dl is not None:
            self.set_launch_url(self._registration.get_deeplink_launch_url())
        launch_message, state = self.get_launch_data()
        if self._dl is not None:
            launch_message["https://purl.imsglobal.org/spec/lti/claim/message_type"] = "LtiDeepLinkingRequest"
            launch_message.update(self._deep_linking_launch_data)
        mode = self.hint.get("mode", "")
        now = int(time.time())
        launch_message.update({"iat": now, "exp": now + 300})
        key, kid = self.lms.private_key, self._registration.get_kid()
        if mode == "forged":
            key = self.lms.rogue_key  # another key, under the platform's kid
        elif mode == "audience":
            launch_message.update({"aud": "another-tool", "azp": "another-tool"})
        elif mode == "expired":
            launch_message.update({"iat": now - 1200, "exp": now - 600})
        elif mode == "future":
            launch_message.update({"iat": now + 600, "exp": now + 900})
        elif mode == "deployment":
            launch_message["https://purl.imsglobal.org/spec/lti/claim/deployment_id"] = "deployment-unknown"
        elif mode == "issuer":
            launch_message["iss"] = "http://localhost:1/not-registered"
        launch_message.update(self.lms.next_claims)  # the claims a test makes malformed (signed all the same)
        self.lms.next_claims = {}
        id_token = Registration.encode_and_sign(launch_message, key, headers={"kid": kid})
        return {"state": state, "id_token": id_token}

    def render_launch_form(self, launch_data: dict, **kwargs: Any) -> Response:
        self.lms.last_launch = dict(launch_data)
        return HTMLResponse(launch_form(launch_data))


def launch_form(data: dict) -> str:
    """The auto-submitting form an LMS answers its authentication request with."""
    e = html.escape
    return (f'<!doctype html><form id="f" method="post" action="{e(data["launch_url"])}">'
            f'<input type="hidden" name="id_token" value="{e(data["id_token"])}">'
            f'<input type="hidden" name="state" value="{e(data["state"])}"></form>'
            '<script>document.getElementById("f").submit()</script>')


class Grades(AssignmentsGradesService):
    lms: LMS

    def update_score(self, line_item_id: str, score: dict) -> UpdateScoreStatus:
        self.lms.scores.append({"lineitem": line_item_id, **score})
        return UpdateScoreStatus.SUCCESS

    def find_lineitems(self, **kwargs: Any) -> dict:
        return {"content": list(self.lms.lineitems.values()), "has_next": False, "next": None}

    def find_lineitem(self, line_item_id: str) -> dict:
        return self.lms.lineitems[line_item_id]

    def create_lineitem(self, creation_data: dict) -> dict:
        raise NotImplementedError

    def update_lineitem(self, update_data: dict) -> dict:
        raise NotImplementedError

    def delete_lineitem(self, line_item_id: str) -> None:
        raise NotImplementedError

    def get_results(self, line_item_id: str, **kwargs: Any) -> dict:
        return {"content": [], "has_next": False, "next": None}


class LMS:
    """The platform, with what the tests look at: ``scores``, ``deep_link_items``, ``links``."""

    def __init__(self, tool_url: str):
        self.port = free_port()
        self.url = f"http://localhost:{self.port}"
        self.tool_url = tool_url
        self.client_id = "grader-client-1"
        self.deployment_id = "deployment-1"
        self.private_key, self.public_key = _key_pair()
        self.rogue_key, _ = _key_pair()
        self.scores: list[dict] = []
        self.deep_link_items: list[dict] = []
        self.links: dict[str, dict] = {}
        self.lineitems: dict[str, dict] = {}
        self.last_launch: dict | None = None
        self.next_claims: dict[str, Any] = {}  # claims that replace the next id_token's own (once)
        self.tool_key_set: dict | None = None  # the tool's keys given by hand (a tool it cannot reach)
        self.jwks_fetches = 0  # how often the tool fetched the platform's keys
        self.ags_status: int | None = None  # when set, the score endpoint answers this (503: the LMS is down)
        self.app = self._app()
        self._server: uvicorn.Server | None = None

    def registration(self) -> Registration:
        return (Registration().set_iss(self.url).set_client_id(self.client_id).set_deployment_id(self.deployment_id)
                .set_oidc_login_url(f"{self.tool_url}/lti/login").set_launch_url(f"{self.tool_url}/lti/launch")
                .set_deeplink_launch_url(f"{self.tool_url}/lti/launch")
                .set_tool_key_set_url(f"{self.tool_url}/lti/jwks.json")
                .set_platform_public_key(self.public_key).set_platform_private_key(self.private_key)
                .set_tool_key_set(self.tool_key_set))  # None: fetched from the tool's keyset URL

    def conf(self) -> PlatformConf:
        conf = PlatformConf(lms=self)
        conf.get_registration()
        return conf

    def rotate_key(self) -> None:
        """A new key pair (a new kid); the JWKS serves only the new one."""
        self.private_key, self.public_key = _key_pair()

    def tool_args(self) -> list[str]:
        """``grader lti add-platform`` options for this platform."""
        return ["--issuer", self.url, "--client-id", self.client_id, "--deployment-id", self.deployment_id,
                "--auth-url", f"{self.url}/auth", "--token-url", f"{self.url}/token", "--jwks-url", f"{self.url}/jwks"]

    def course_url(self, link: str, user: str, mode: str = "") -> str:
        return f"{self.url}/course/{quote(link)}?user={quote(user)}" + (f"&mode={mode}" if mode else "")

    def _app(self) -> FastAPI:
        app = FastAPI()
        lms = self

        async def meta(request: Request) -> dict:
            form = dict(await request.form()) if request.method == "POST" and "form" in \
                request.headers.get("content-type", "") else {}
            body = await request.body()
            return {"method": request.method, "form_data": form, "get_data": dict(request.query_params),
                    "headers": request.headers, "content_type": request.headers.get("content-type"),
                    "path": request.url.path, "json": json.loads(body) if body and not form else None}

        @app.get("/course/{link}")
        def course(link: str, user: str, mode: str = ""):
            login = Login(None, lms.conf())
            login.set_lti_message_hint(hint=json.dumps({"link": link, "mode": mode}))
            return login.initiate_login(user)

        @app.get("/frame/{link}")
        def frame(link: str, user: str):  # the activity embedded in the course page (Moodle's "Embed")
            return HTMLResponse(f'<h1>Course</h1><iframe id="activity" width="900" height="600" '
                                f'src="/course/{quote(link)}?user={quote(user)}"></iframe>')

        @app.get("/auth")
        def auth(request: Request):
            launch = Launch(None, lms.conf())  # type: ignore[arg-type]
            launch.lms, launch.query = lms, dict(request.query_params)
            return launch.lti_launch()

        @app.get("/replay")
        def replay():
            assert lms.last_launch is not None
            return HTMLResponse(launch_form(lms.last_launch))

        @app.get("/jwks")
        def jwks():
            lms.jwks_fetches += 1
            return lms.conf().get_jwks()

        @app.post("/token")
        async def token(request: Request):
            return lms.conf().get_access_token(dict(await request.form()))

        @app.post("/deep-link/return")
        async def deep_link_return(request: Request):
            items = lms.conf().validate_deeplinking_resp(dict(await request.form()))
            lms.deep_link_items.extend(items)
            for item in items:  # each becomes an activity with its own gradebook column
                n = len(lms.links) + 1
                lms.lineitems[f"li-{n}"] = {"id": f"{lms.url}/ags/lineitems/li-{n}", **item.get("lineItem", {})}
                lms.links[f"rl-{n}"] = {"title": item.get("title"), "custom": item.get("custom") or {},
                                        "lineitem": f"li-{n}", "url": item.get("url")}
            return HTMLResponse(f'<p id="added">added {len(items)} activity: '
                                f'{html.escape(", ".join(i.get("title") or "" for i in items))}</p>')

        @app.post("/ags/lineitems/{line_item_id}/scores")
        async def scores(line_item_id: str, request: Request):
            if lms.ags_status is not None:
                return JSONResponse({"detail": "the gradebook is unavailable"}, status_code=lms.ags_status)
            service = Grades(PlatformRequest(await meta(request)), lms.conf(), f"{lms.url}/ags/lineitems",
                             f"{lms.url}/ags/lineitems/{line_item_id}")
            service.lms = lms
            resp = service.handle_resp(service.handle_update_score, line_item_id=line_item_id)
            return JSONResponse(resp.result, status_code=resp.code, media_type=resp.media_type)

        return app

    def start(self) -> LMS:
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning")
        self._server = uvicorn.Server(config)
        threading.Thread(target=self._server.run, daemon=True).start()
        deadline = time.time() + 10
        while not self._server.started:
            if time.time() > deadline:
                raise RuntimeError("the LMS did not start")
            time.sleep(0.05)
        return self

    def stop(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
