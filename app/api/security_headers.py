"""Security headers on every response: a Content-Security-Policy with a per-response script nonce, no framing,
no MIME sniffing, no referrer to other sites; HSTS when served over TLS; API answers are not cached."""

from __future__ import annotations

import secrets

CSP = (
    "default-src 'self'; script-src 'self' 'nonce-{nonce}'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; font-src 'self' data:; connect-src 'self'; worker-src 'self' blob:; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
STATIC_HEADERS = (
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"same-origin"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=()"),
)
HSTS = (b"strict-transport-security", b"max-age=31536000")


class SecurityHeaders:
    """ASGI middleware. The nonce is in request.state.csp_nonce (templates: `csp_nonce()`)."""

    def __init__(self, app, api_prefix: str = "/api/"):
        self.app, self.api_prefix = app, api_prefix

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        nonce = secrets.token_urlsafe(16)
        scope.setdefault("state", {})["csp_nonce"] = nonce
        added = [(b"content-security-policy", CSP.format(nonce=nonce).encode()), *STATIC_HEADERS]
        if scope.get("scheme") == "https":
            added.append(HSTS)
        no_store = scope["path"].startswith(self.api_prefix)

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {name.lower() for name, _ in headers}
                headers += [(name, value) for name, value in added if name not in names]
                if no_store and b"cache-control" not in names:
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        return await self.app(scope, receive, send_with_headers)
