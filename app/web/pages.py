"""Server-rendered HTML: a small layout and the pages' bodies. Plain HTML forms, a few lines of vanilla JS."""

from __future__ import annotations

import json
from html import escape

import plotly

PLOTLY_JS_ROUTE = f"/static/plotly-{plotly.__version__}.min.js"

STYLE = """
body { font-family: system-ui, sans-serif; margin: 0 2rem 2rem; color: #222; }
header { display: flex; gap: 1.5rem; align-items: baseline; border-bottom: 1px solid #ccc; margin-bottom: 1rem; }
table { border-collapse: collapse; font-size: 0.9rem; } td, th { border: 1px solid #ddd; padding: 0.2rem 0.5rem; }
.row { display: flex; gap: 2rem; flex-wrap: wrap; } .row > div { flex: 1 1 480px; min-width: 0; }
.error { color: #a00; } progress { width: 12rem; } textarea { width: 100%; font-family: monospace; }
"""

POLL_JS = """
for (const el of document.querySelectorAll('[data-job]')) {
  const tick = async () => {
    const r = await fetch('/api/v1/jobs/' + el.dataset.job, {credentials: 'same-origin'});
    if (!r.ok) return;
    const job = await r.json();
    el.querySelector('progress').value = job.progress;
    const eta = job.eta_s == null ? '' : ', about ' + Math.round(job.eta_s) + ' s left';
    el.querySelector('.status').textContent = job.status + ' ' + Math.round(100 * job.progress) + '%' + eta
      + (job.message ? ' (' + job.message + ')' : '') + (job.error ? ' ' + job.error.split('\\n')[0] : '');
    if (job.status === 'queued' || job.status === 'running') setTimeout(tick, 1000);
    else if (job.status === 'succeeded' && el.dataset.reload) location.reload();
  };
  tick();
}
"""


def layout(title: str, body: str, logged_in: bool = True) -> str:
    nav = (
        '<a href="/">subjects</a><form method="post" action="/logout" style="margin-left:auto">'
        '<button type="submit">log out</button></form>'
        if logged_in
        else ""
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>
<style>{STYLE}</style><script src="{PLOTLY_JS_ROUTE}"></script></head>
<body><header><h1>Balance regions</h1>{nav}</header>
<h2>{escape(title)}</h2>
{body}
<script>{POLL_JS}</script>
</body></html>"""


def login_page(error: str | None = None) -> str:
    message = f'<p class="error">{escape(error)}</p>' if error else ""
    body = f"""{message}
<form method="post" action="/login">
  <label>API key <input type="password" name="api_key" id="api_key" required size="50"></label>
  <button type="submit" id="login">log in</button>
</form>
<p>Keys are created with <code>balance users create --clinic NAME --email E</code>. The key is kept in a
same-site, HTTP-only cookie; the API also accepts it in the <code>X-API-Key</code> header.</p>"""
    return layout("Log in", body, logged_in=False)


def table(headers: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{cell}</td>" for cell in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def job_progress(job_id: int, reload_on_success: bool = True) -> str:
    reload = ' data-reload="1"' if reload_on_success else ""
    return (
        f'<div class="job" data-job="{job_id}"{reload}>job #{job_id}: <progress max="1" value="0"></progress> '
        f'<span class="status">…</span></div>'
    )


def json_block(data: object) -> str:
    return f"<pre>{escape(json.dumps(data, indent=1, default=str))}</pre>"
