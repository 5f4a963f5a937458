"""Every error the service answers with, mapped to HTTP in this one place.

Bodies are always JSON ``{"error": code, "detail": message}``.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from renderer.errors import (
    GPUError,
    InputError,
    LentimuxError,
    ProfileError,
    RenderInterrupted,
    ShaderError,
    UnknownProfileError,
)
from server.options import OptionsError, flags_as_fields
from server.worker import QueueFull

# uvicorn's channel for everything but access lines, so that a failure is logged beside
# the server's own messages, in their format.
log = logging.getLogger("uvicorn.error")


class ErrorBody(BaseModel):
    """The body of every error answer."""

    error: str = Field(description="a stable code: bad_input, invalid_option, queue_full, …")
    detail: str = Field(description="what went wrong, naming the field or file")


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    422: {"model": ErrorBody, "description": "An invalid option, profile value or parameter"},
    "4XX": {"model": ErrorBody, "description": "The request cannot be served as it is"},
    "5XX": {"model": ErrorBody, "description": "The server cannot serve it now (503: retry)"},
}
"""The error answers of every route, for the OpenAPI description (FastAPI's own 422
shape, ``{"detail": [...]}``, is never sent: install_error_handlers answers instead)."""


STATUS: dict[str, int] = {
    # The request as sent
    "bad_input": 400,  # an image or file that cannot be used (InputError)
    "bad_request": 400,  # not HTTP or multipart as it should be
    "bad_name": 400,  # a profile name that is no name
    "lossy_format": 400,
    "unauthorized": 401,
    "forbidden": 403,
    "not_found": 404,
    "profile_not_found": 404,
    "method_not_allowed": 405,
    "upload_stalled": 408,
    "upload_too_slow": 408,
    "profile_exists": 409,
    "shipped_profile": 409,
    "too_large": 413,
    "unsupported_media_type": 415,
    "invalid_option": 422,
    "invalid_profile": 422,
    "invalid_request": 422,
    "client_gone": 499,  # no one hears it: counted under it
    # The server
    "internal": 500,
    "profile_storage": 500,
    "render_failed": 500,
    "shader_failed": 500,
    "gpu_unavailable": 503,
    "not_ready": 503,
    "queue_full": 503,
    "shutting_down": 503,
    "timeout": 503,
}
"""Every error code the service answers with, and its HTTP status: the one table."""


class ServiceError(Exception):
    """An error raised by the HTTP layer itself, by its code (its status from STATUS)."""

    def __init__(self, code: str, detail: str, headers: dict[str, str] | None = None):
        super().__init__(detail)
        self.status, self.code, self.detail, self.headers = STATUS[code], code, detail, headers


# Most specific first: the first matching row wins.
ERROR_TABLE: list[tuple[type[BaseException], str]] = [
    (UnknownProfileError, "profile_not_found"),
    (OptionsError, "invalid_option"),
    (ProfileError, "invalid_profile"),
    (InputError, "bad_input"),
    (QueueFull, "queue_full"),
    # Interrupted only for a server that stops (a request that left is answered already).
    (RenderInterrupted, "shutting_down"),
    # A shader that does not compile stays broken: no Retry-After, unlike GPU trouble.
    (ShaderError, "shader_failed"),
    (GPUError, "gpu_unavailable"),
    (LentimuxError, "render_failed"),
]
_RETRY = {"queue_full": "1", "gpu_unavailable": "5", "timeout": "1", "shutting_down": "5"}
_HTTP_CODES = {
    STATUS[code]: code
    for code in (
        "bad_request",
        "unauthorized",
        "forbidden",
        "not_found",
        "method_not_allowed",
        "too_large",
        "unsupported_media_type",
    )
}
"""Starlette's own answers (a route or method that is not there), by status."""


MAX_DETAIL_CHARS = 2000
"""The longest ``detail`` sent; a longer one (it quotes the request) is cut."""


def error_response(
    code: str, detail: str, headers: dict[str, str] | None = None, status: int | None = None
) -> JSONResponse:
    """The answer for ``code`` (its status from STATUS, unless one of Starlette's own
    is given), its body ``{"error": code, "detail": detail}``."""
    status = STATUS[code] if status is None else status
    headers = dict(headers or {})
    if code in _RETRY:
        headers.setdefault("Retry-After", _RETRY[code])
    if len(detail) > MAX_DETAIL_CHARS:  # a message quoting what a client sent: a megabyte, say
        detail = detail[:MAX_DETAIL_CHARS] + " … (cut)"
    return JSONResponse({"error": code, "detail": detail}, status_code=status, headers=headers)


def response_for(exc: BaseException) -> JSONResponse:
    # Middleware built on task groups hands errors over wrapped: answer for the first inside.
    while isinstance(exc, BaseExceptionGroup) and exc.exceptions:
        exc = exc.exceptions[0]
    if isinstance(exc, ServiceError):
        if exc.status == 500:  # the server's own trouble (its profile folder): the operator's
            log.error("%s: %s", exc.code, exc.detail)
        return error_response(exc.code, exc.detail, exc.headers)
    for kind, code in ERROR_TABLE:
        if isinstance(exc, kind):
            if STATUS[code] == 500:  # the installation's or the renderer's fault
                log.error("%s: %s", code, exc, exc_info=exc)
            return error_response(code, flags_as_fields(str(exc) or code))
    # A bug: the client learns only that; the traceback goes to the server's log.
    log.error("internal error answering a request", exc_info=exc)
    return error_response("internal", "internal error")


def _methods_of(request: Request) -> list[str]:
    """Every method some route of the request's path answers (Starlette's 405 names only
    the first route that matched the path; a path may have one route a method)."""
    methods: set[str] = set()
    for route in getattr(request.app.state, "routes", []):
        match, _ = route.matches(request.scope)
        if match != Match.NONE:
            methods.update(getattr(route, "methods", None) or ())
    return sorted(methods)


def install_error_handlers(app: FastAPI) -> None:
    async def handle_known(_: Request, exc: Exception) -> JSONResponse:
        return response_for(exc)

    async def handle_validation(_: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        problems = []
        # A query parameter is an option of the route, as a form field is of a render:
        # the same code for the same mistake, whichever check caught it.
        all_query = bool(exc.errors()) and all(
            tuple(item.get("loc", ()))[:1] == ("query",) for item in exc.errors()
        )
        for item in exc.errors():
            location = tuple(item.get("loc", ()))
            if item.get("type") == "json_invalid":  # pydantic's "0: JSON decode error"
                reason = (item.get("ctx") or {}).get("error", "")
                problems.append(f"body: not valid JSON{f' ({reason})' if reason else ''}")
                continue
            if location == ("body",) and item.get("type") in ("missing", "dict_type"):
                # Nothing, a JSON array or number, or a TOML or form body.
                problems.append("body: a JSON object is required (Content-Type: application/json)")
                continue
            # Named as the client sent it: `view`, not FastAPI's `query.view`.
            if location and location[0] in ("body", "query", "path", "header"):
                location = location[1:]
            field = ".".join(str(part) for part in location) or "request"
            problems.append(f"{field}: {item.get('msg', 'invalid')}")
        code = "invalid_option" if all_query else "invalid_request"
        return error_response(code, "; ".join(problems))

    async def handle_http(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        code = _HTTP_CODES.get(exc.status_code, "http_error")
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(_methods_of(request))
        return error_response(code, str(exc.detail), headers, status=exc.status_code)

    app.add_exception_handler(ServiceError, handle_known)
    app.add_exception_handler(LentimuxError, handle_known)
    app.add_exception_handler(QueueFull, handle_known)
    app.add_exception_handler(RequestValidationError, handle_validation)
    app.add_exception_handler(StarletteHTTPException, handle_http)
