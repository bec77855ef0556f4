"""The OpenAPI document, with the schemas that routes reading their own bodies refer to (the margins body) in
its components, so that every $ref resolves."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from app.models.schemas import MarginsRequest

REFERENCED: tuple[type[BaseModel], ...] = (MarginsRequest,)


def install(app: FastAPI, models: tuple[type[BaseModel], ...] = REFERENCED) -> None:
    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for model in models:
                body = model.model_json_schema(ref_template="#/components/schemas/{model}")
                for name, definition in body.pop("$defs", {}).items():
                    components.setdefault(name, definition)
                components.setdefault(model.__name__, body)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
