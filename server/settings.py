"""Service settings: flags of ``lentimux serve`` or ``LENTIMUX_*`` environment variables."""

from __future__ import annotations

import ipaddress
from pathlib import Path

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class ServerSettings(BaseSettings):
    # The attribute docstrings are the settings' descriptions: `lentimux serve --help` lists them.
    model_config = SettingsConfigDict(
        env_prefix="LENTIMUX_", frozen=True, use_attribute_docstrings=True
    )

    host: str = "127.0.0.1"
    """Address to bind; loopback unless the operator says otherwise."""
    port: int = Field(8000, ge=0, le=65535)
    """Port to listen on."""
    profiles_dir: Path = Path("profiles")
    """Where user profiles live (created on the first PUT); shipped ones are read-only."""
    device: int | None = Field(None, ge=0)
    """EGL device index of the render worker."""
    require_gpu: bool = False
    """1: refuse to start on a software rasteriser (llvmpipe), so that a host whose GPU
    driver is not reached fails at once instead of serving tens of times slower."""
    token: str | None = None
    """Bearer token; when set, every profile write needs it."""
    token_for_render: bool = False
    """Also require the token for what decodes or renders: /v1/render, /v1/budget and
    /v1/patterns."""
    allow_open_bind: bool = False
    """Allow a non-loopback address without a token."""
    queue_size: int = Field(8, ge=1, le=1024)
    """Render jobs waiting at most; beyond that requests get 503 with Retry-After."""
    request_timeout_s: float = Field(60.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    """This long after its body has come, a render's client gets 503 (decoding and the
    wait for the GL count); its job is dropped if it has not begun, and stopped at its
    next stage or pass if it has (a draw cannot be interrupted; encoding its answer is
    not counted)."""
    shutdown_grace_s: int = Field(10, ge=0, le=3600)
    """On SIGTERM, how many seconds requests in flight may go on; those still open then are
    answered 503 shutting_down (a render already on the GL thread stops at its next stage
    or pass)."""
    upload_idle_timeout_s: float = Field(30.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    """A request body of which no byte came for this long is answered 408 and dropped:
    a client stalled mid-upload holds no connection for ever."""
    upload_timeout_s: float = Field(300.0, gt=0.0, le=86400.0, allow_inf_nan=False)
    """A request body not whole this long after its first part is answered 408 and
    dropped, however steadily it trickles: a slow client holds a queue place no longer."""
    max_upload_bytes: int = Field(256 * 1024 * 1024, ge=1024)
    """Largest request body."""
    max_pixels: int = Field(64 * 1024 * 1024, ge=1)
    """Largest image (width x height) accepted, read from the header before decoding."""
    max_panel_pixels: int = Field(8192 * 8192, ge=1)
    """Largest panel (and so quilt) a profile may ask for, and largest mesh grid (nodes)."""

    @field_validator("token")
    @classmethod
    def _not_empty(cls, token: str | None) -> str | None:
        # An empty LENTIMUX_TOKEN= reads as a token that an empty header matches.
        if token is not None and not token.strip():
            raise ValueError("is empty; give a token, or unset it to serve without one")
        if token is not None and token != token.strip():
            # HTTP trims a header's value: such a token could never be matched.
            raise ValueError("begins or ends with white space, which no request can send")
        return token

    @field_validator("profiles_dir", mode="before")
    @classmethod
    def _unset_when_empty(cls, path: object) -> object:
        # LENTIMUX_PROFILES_DIR="" is no folder named, as the CLI reads it: ./profiles.
        return Path("profiles") if isinstance(path, str) and not path.strip() else path

    @field_validator("profiles_dir")
    @classmethod
    def _not_a_file(cls, path: Path) -> Path:
        # Missing is fine (the first PUT creates it); a file in its place never will be.
        if path.exists() and not path.is_dir():
            raise ValueError(f"{path} is a file, not a folder of profiles")
        return path

    @model_validator(mode="after")
    def _render_token_needs_a_token(self) -> ServerSettings:
        # Asked to guard renders with no token to guard them with: they would be open.
        if self.token_for_render and self.token is None:
            raise ValueError(
                "LENTIMUX_TOKEN_FOR_RENDER asks renders for a token, but LENTIMUX_TOKEN "
                "sets none: renders would be open to anyone"
            )
        return self

    @classmethod
    def described(cls) -> str:
        """Every setting as its environment variable, default and description."""
        import textwrap

        lines = []
        for name, field in cls.model_fields.items():
            default = "unset" if field.default is None else f"{field.default}"
            what = " ".join((field.description or "").split())
            text = f"LENTIMUX_{name.upper()} ({default}): {what}"
            lines += textwrap.wrap(text, 78, initial_indent="  ", subsequent_indent="      ")
        return "\n".join(lines)

    def bind_is_loopback(self) -> bool:
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False
