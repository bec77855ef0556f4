"""POST /api/v1/regions/{id}/margins: recoverability and margins of COM states against a stored region."""

from __future__ import annotations

import json

import numpy as np
import orjson
from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import PlainTextResponse, Response
from pydantic import ValidationError

from app.api.deps import ClinicDep, DbDep, IdPath, LookupsDep, SettingsDep
from app.core.db import Database
from app.core.errors import InputError
from app.core.lookups import LookupCache
from app.formats.margins_csv import COLUMNS, margins_csv
from app.models.schemas import MarginsRequest, MarginsResponse
from app.models.tables import Region
from app.services import regions as views
from app.services.recordings import margins_input
from app.services.recordings.form import method_from_form, subject_from_form, subject_properties

router = APIRouter(prefix="/regions", tags=["margins"])

INLINE_STATES = 64
"""Requests with at most this many states are answered on the event loop (tens of microseconds of work,
less than the hop to a worker thread); larger ones, and a region's first request, go to a thread."""

REQUEST_BODY = {
    "required": True,
    "content": {
        "application/json": {"schema": {"$ref": "#/components/schemas/MarginsRequest"}},  # app/api/openapi.py
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "properties": {
                    "file": {
                        "type": "string",
                        "format": "binary",
                        "description": "columns time, com_x, com_v (or time_s, com_x_m, com_v_m_s), or a BDS "
                        "recording; separated by commas, tabs or spaces",
                    },
                    **subject_properties("BDS only: "),
                },
                "required": ["file"],
            }
        },
        "text/csv": {
            "schema": {"type": "string", "description": "columns time, com_x, com_v or time_s, com_x_m, com_v_m_s"}
        },
    },
}


async def _parse(request: Request, max_states: int):
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type == "multipart/form-data":
        form = await request.form(max_files=1, max_fields=8)
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise InputError("file", "upload a CSV or BDS file in the form field 'file'")
        text = (await upload.read()).decode("utf-8-sig", errors="replace")
        subject = subject_from_form(form, required=False)
        return margins_input.from_csv(text, max_states, subject, method_from_form(form))
    if content_type in ("text/csv", "text/plain"):
        return margins_input.from_csv((await request.body()).decode("utf-8-sig", errors="replace"), max_states)
    try:
        raw = json.loads(await request.body())  # stdlib json: reads NaN, so the validator can name the field
    except RecursionError:
        raise InputError("body", "JSON nested too deeply", "at most a few hundred levels") from None
    except ValueError as e:
        raise InputError("body", f"invalid JSON ({str(e)[:200]})") from None
    if isinstance(raw, dict):
        states, trajectory = raw.get("states"), raw.get("trajectory")
        if isinstance(states, list):
            margins_input.check_count(len(states), max_states, "states")
        if isinstance(trajectory, dict) and isinstance(trajectory.get("time"), list):
            margins_input.check_count(len(trajectory["time"]), max_states, "trajectory")
    try:
        body = MarginsRequest.model_validate(raw)
    except ValidationError as e:
        raise RequestValidationError([{**err, "loc": ("body", *err["loc"])} for err in e.errors()]) from None
    return margins_input.from_request(body)


@router.post("/{region_id}/margins", response_model=MarginsResponse, openapi_extra={"requestBody": REQUEST_BODY})
async def region_margins(
    region_id: IdPath, request: Request, clinic: ClinicDep, db: DbDep, settings: SettingsDep, lookups: LookupsDep
) -> Response:
    """JSON {"states": [[x, v], ...]} or {"trajectory": {"time", "com_x", "com_v"}}, or a CSV (upload or body), or
    a BDS recording (upload, with the form fields mass_kg and ankle_ap_m; its COM trace by `method`).

    Per state: recoverable, margin_m (signed distance to the BR in the (x, v/omega) plane, + inside), xcom_m,
    mos_toe_m, mos_heel_m, inside_lip; for a trajectory also its summary."""
    states, time = await _parse(request, settings.max_states_per_request)
    region = await _region(db, lookups, clinic.id, region_id)
    if len(states) <= INLINE_STATES and views.margin_cache.ready(region):
        return Response(_answer(region, states, time), media_type="application/json")
    return Response(await run_in_threadpool(_answer, region, states, time), media_type="application/json")


@router.post(
    "/{region_id}/margins.csv",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/csv": {}}, "description": "time_s (trajectories), " + ", ".join(COLUMNS)}},
    openapi_extra={"requestBody": REQUEST_BODY},
)
async def region_margins_csv(
    region_id: IdPath, request: Request, clinic: ClinicDep, db: DbDep, settings: SettingsDep, lookups: LookupsDep
) -> PlainTextResponse:
    """The margins of the same inputs as CSV, one row per state: time_s (for a trajectory), com_x_m, com_v_m_s,
    recoverable (1/0), margin_m, xcom_m, mos_toe_m, mos_heel_m, inside_lip (1/0). It can be sent back as is."""
    states, time = await _parse(request, settings.max_states_per_request)
    region = await _region(db, lookups, clinic.id, region_id)
    text = await run_in_threadpool(lambda: margins_csv(views.margin_cache.get(region), states, time))
    return PlainTextResponse(text, media_type="text/csv")


async def _region(db: Database, lookups: LookupCache, clinic_id: int, region_id: int) -> Region:
    """The region (a clinic's own or a reference), remembered for lookup_cache_seconds."""
    key = ("region", clinic_id, region_id)
    region = lookups.get(key)
    if region is None or not views.margin_cache.ready(region):  # a region read again warms its margin grid
        region = await run_in_threadpool(_load_region, db, clinic_id, region_id)
        lookups.put(key, region)
    return region


def _load_region(db: Database, clinic_id: int, region_id: int) -> Region:
    """The region, with its stored margin grid loaded into the cache (a region stored without one is built
    on its first request)."""
    with db.read() as session:
        region = views.visible_region(session, clinic_id, region_id)
        views.margin_cache.warm(session, region)
        return region


def _answer(region: Region, states: np.ndarray, time: np.ndarray | None) -> bytes:
    body = views.margins_body(region, states, time, as_arrays=True)
    return orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)
