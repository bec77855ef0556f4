"""Failed authentication is limited and logged; a login ends the user's older sessions (issue 35, item 9)."""

from __future__ import annotations

import logging

import pytest
from fastapi.testclient import TestClient
from service_fixtures import csrf_token, login, migrated_database, new_key, settings_for

from app.api.deps import SESSION_COOKIE
from app.core.security import FailedAuthLimiter
from app.main import create_app

MAX_FAILURES = 5


@pytest.fixture
def app_and_key(tmp_path):
    def make(**overrides):
        settings = settings_for(tmp_path, auth_max_failures=MAX_FAILURES, **overrides)
        db = migrated_database(settings)
        made.append(db)
        return create_app(settings), new_key(db, "Auth clinic", "a@example.org")

    made = []
    yield make
    for db in made:
        db.dispose()


def test_wrong_api_keys_are_limited_per_client_and_logged(app_and_key, caplog):
    app, key = app_and_key()
    with TestClient(app) as client, caplog.at_level(logging.WARNING, logger="balance.auth"):
        wrong = [client.get("/api/v1/subjects", headers={"X-API-Key": f"bk_wrong{i}"}) for i in range(MAX_FAILURES)]
        assert [r.status_code for r in wrong] == [401] * MAX_FAILURES
        limited = client.get("/api/v1/subjects", headers={"X-API-Key": "bk_wrong-again"})
        assert limited.status_code == 429 and 1 <= int(limited.headers["Retry-After"]) <= 60
        assert "too many failed API keys" in limited.json()["detail"]
        # The address is blocked, the right key included: a guess is never checked while it is.
        assert client.get("/api/v1/subjects", headers={"X-API-Key": key}).status_code == 429
    logged = [r.getMessage() for r in caplog.records if r.name == "balance.auth"]
    assert len(logged) == MAX_FAILURES and "testclient" in logged[0] and "'bk_wrong0'" in logged[0]
    assert "refused (429)" in logged[-1]


def test_failed_logins_are_limited(app_and_key):
    app, _ = app_and_key()
    with TestClient(app) as client:
        token = csrf_token(client.get("/").text)
        statuses = [
            client.post("/login", data={"api_key": f"bk_guess{i}", "csrf_token": token}).status_code
            for i in range(MAX_FAILURES + 1)
        ]
        assert statuses == [401] * MAX_FAILURES + [429]


def test_the_limit_holds_per_key_prefix_and_ends_with_its_window():
    now = [0.0]
    limiter = FailedAuthLimiter(3, 60.0, clock=lambda: now[0])
    for address in ("10.0.0.1", "10.0.0.2", "10.0.0.3"):  # one prefix tried from three addresses
        assert limiter.retry_after(address, "bk_AbCdEfG") is None
        limiter.failed(address, "bk_AbCdEfG")
        now[0] += 1
    assert limiter.retry_after("10.0.0.9", "bk_AbCdEfG") == 57  # a fourth address, the same prefix
    assert limiter.retry_after("10.0.0.9", "bk_other12") is None
    now[0] = 60.0  # the first failure leaves the window
    assert limiter.retry_after("10.0.0.9", "bk_AbCdEfG") is None


def read_with(client: TestClient, cookie: str) -> int:
    """The status of a read with this session cookie alone."""
    client.cookies.clear()
    client.cookies.set(SESSION_COOKIE, cookie)
    return client.get("/api/v1/subjects").status_code


def test_a_login_ends_the_older_sessions_of_its_user(app_and_key):
    app, key = app_and_key(lookup_cache_seconds=5)  # the older session is remembered: it must be forgotten
    with TestClient(app) as client:
        assert login(client, key).status_code == 303
        first = client.cookies[SESSION_COOKIE]
        assert client.get("/api/v1/subjects").status_code == 200  # read with the cookie: now cached
        assert login(client, key).status_code == 303
        second = client.cookies[SESSION_COOKIE]
        assert second != first
        assert read_with(client, first) == 401
        assert read_with(client, second) == 200


def test_older_sessions_may_be_kept(app_and_key):
    app, key = app_and_key(end_older_sessions=False)
    with TestClient(app) as client:
        login(client, key)
        first = client.cookies[SESSION_COOKIE]
        login(client, key)
        second = client.cookies[SESSION_COOKIE]
        assert [read_with(client, cookie) for cookie in (first, second)] == [200, 200]
