"""What the LTI endpoints and the score poster share, made once per app (``app.state.lti``)."""

from __future__ import annotations

import threading

from starlette.requests import Request

from grader.service.lti.config import ToolConf, tool_keys
from grader.service.lti.launch import JwksCache
from grader.service.lti.scores import ScorePoster
from grader.service.store import Store
from grader.settings import Settings


class LtiTool:
    def __init__(self, settings: Settings, store: Store):
        self.settings = settings
        self.store = store
        self.jwks = JwksCache()
        self.poster = ScorePoster(settings, store, self.conf)
        self._keys: tuple[str, str] | None = None
        self._lock = threading.Lock()

    @property
    def keys(self) -> tuple[str, str]:
        """The tool's (private, public) PEM pair, generated on first use (DATA_DIR/lti/tool-key.pem)."""
        with self._lock:
            if self._keys is None:
                self._keys = tool_keys(self.settings.data_dir)
            return self._keys

    def conf(self) -> ToolConf:
        """pylti1p3's tool configuration, with the platforms file as it is now."""
        return ToolConf(self.settings.data_dir, self.keys)

    def url(self, request: Request, path: str) -> str:
        """``path`` on the tool's public address (GRADER_PUBLIC_URL, else the request's own)."""
        base = self.settings.public_url or str(request.base_url)
        return base.rstrip("/") + path

    def start(self) -> None:
        self.poster.start()

    def stop(self) -> None:
        self.poster.stop()
