"""CSRF protection of the dashboard's forms: a token in every form, checked on every POST, login included.

Logged in, the token is the session's own (stored with it, app/web/sessions.py). Before login it is the value
of a pre-session cookie (`balance_csrf`, set by `CsrfCookie` on the first dashboard response), sent back in
the form: another site can make the browser send the cookie but cannot read it, so it cannot fill the form.
A POST whose Origin (or Sec-Fetch-Site) names another origin is refused before the token is read: a page on
another port of the same host is same-site, so the cookie's SameSite alone does not stop it.

In templates: `{{ csrf_input() }}` inside every `<form method="post">` (the hidden input), `{{ csp_nonce() }}`
on inline scripts, `{{ html | nonced }}` for trusted HTML with scripts in it (the Plotly figures).
"""

from __future__ import annotations

import re
import secrets

from fastapi import HTTPException, Request, status
from fastapi.templating import Jinja2Templates
from jinja2 import pass_context
from markupsafe import Markup, escape
from starlette.requests import cookie_parser

from app.api.deps import SAFE_METHODS, SESSION_COOKIE, get_db, get_lookups
from app.services import sessions

CSRF_COOKIE = "balance_csrf"
CSRF_FIELD = "csrf_token"
TOKEN_PATTERN = re.compile(r"^[A-Za-z0-9_-]{43}$")
REFUSED = "form refused: it was not sent from this site's own page, or it is stale; reload the page and submit again"


def new_token() -> str:
    return secrets.token_urlsafe(32)


def form_token(request: Request) -> str:
    """The token the page's forms must carry: the session's, or the pre-session cookie's."""
    found = getattr(request.state, "dashboard_session", None)
    if found is not None:
        return found.csrf_token
    return request.state.csrf_cookie


@pass_context
def csrf_input(context) -> Markup:
    """The hidden form field with this page's CSRF token. Put `{{ csrf_input() }}` inside every
    `<form method="post">` of the dashboard; a POST without it (or with another page's) is refused with 403."""
    token = form_token(context["request"])
    return Markup(f'<input type="hidden" name="{CSRF_FIELD}" value="{escape(token)}">')


@pass_context
def csp_nonce(context) -> str:
    """This response's Content-Security-Policy nonce: `<script nonce="{{ csp_nonce() }}">` for inline scripts."""
    return context["request"].state.csp_nonce


@pass_context
def nonced(context, html: str) -> Markup:
    """Trusted HTML (a Plotly figure from app/web/figures.py) with this response's nonce on its inline scripts,
    which the Content-Security-Policy would block otherwise. Never for what a user typed."""
    nonce = context["request"].state.csp_nonce
    return Markup(re.sub(r"<script(?![^>]*\bnonce=)", f'<script nonce="{nonce}"', str(html)))


def install(templates: Jinja2Templates) -> None:
    """Make csrf_input(), csp_nonce() and the `nonced` filter available to the dashboard's templates."""
    templates.env.globals["csrf_input"] = csrf_input
    templates.env.globals["csp_nonce"] = csp_nonce
    templates.env.filters["nonced"] = nonced


def same_origin(request: Request) -> bool:
    """Whether a browser sent this from one of this site's pages (non-browsers send neither header)."""
    origin = request.headers.get("origin")
    if origin is not None:
        return origin == f"{request.url.scheme}://{request.url.netloc}"
    site = request.headers.get("sec-fetch-site")
    return site is None or site in ("same-origin", "none")


async def csrf_protect(request: Request) -> None:
    """Dependency of every dashboard route: a POST must come from this origin and carry the page's token."""
    if request.method in SAFE_METHODS:
        return
    if not same_origin(request):
        raise HTTPException(status.HTTP_403_FORBIDDEN, REFUSED)
    form = await request.form()
    sent = form.get(CSRF_FIELD)
    expected = request.cookies.get(CSRF_COOKIE)
    token = request.cookies.get(SESSION_COOKIE)
    if token:
        found = await sessions.lookup(get_db(request), get_lookups(request), token)
        if found is not None:
            request.state.dashboard_session = found
            expected = found.csrf_token
    if not isinstance(sent, str) or not expected or not secrets.compare_digest(sent.encode(), expected.encode()):
        raise HTTPException(status.HTTP_403_FORBIDDEN, REFUSED)


class CsrfCookie:
    """ASGI middleware: outside /api, make sure the browser has a pre-session CSRF cookie (HttpOnly, SameSite
    Strict, Secure over TLS) and put its value in request.state.csrf_cookie for the forms."""

    def __init__(self, app, api_prefix: str = "/api/"):
        self.app, self.api_prefix = app, api_prefix

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["path"].startswith(self.api_prefix):
            return await self.app(scope, receive, send)
        value = _cookie(scope, CSRF_COOKIE)
        fresh = value is None or not TOKEN_PATTERN.match(value)
        if fresh:
            value = new_token()
        scope.setdefault("state", {})["csrf_cookie"] = value

        async def send_with_cookie(message):
            if fresh and message["type"] == "http.response.start":
                secure = "; Secure" if scope.get("scheme") == "https" else ""
                cookie = f"{CSRF_COOKIE}={value}; Path=/; HttpOnly; SameSite=Strict{secure}"
                message = {**message, "headers": [*message.get("headers", []), (b"set-cookie", cookie.encode())]}
            await send(message)

        return await self.app(scope, receive, send_with_cookie)


def _cookie(scope, name: str) -> str | None:
    for key, value in scope.get("headers") or []:
        if key == b"cookie":
            found = cookie_parser(value.decode("latin-1")).get(name)
            if found is not None:
                return found
    return None
