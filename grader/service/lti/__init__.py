"""LTI 1.3 Advantage: the grader as a tool that Moodle, Canvas or Blackboard launch (docs/LTI.md).

The protocol is pylti1p3's (OIDC login, the id_token's validation, deep linking, the AGS score
service); this package gives it what a FastAPI service has:

``config``    the tool's key pair and the registered platforms, in the data directory
``adapters``  pylti1p3's request, cookie, session-storage and redirect interfaces over Starlette
              and the store (written once, used by every endpoint)
``launch``    the launch's validation as named checks (state, nonce, issuer, audience, signature,
              exp, iat, deployment, message), each failure a :class:`LaunchRefused`
``store``     LTI's tables in grader.db (LMS users, links, the score queue, short-lived values), a
              part of :class:`grader.service.store.Store`
``scores``    the score poster: a queue in SQLite, a thread with back-off, survives restarts
``routes``    /lti/login, /lti/launch, /lti/jwks.json, /lti/enter, /lti/deep-link
"""
