"""Telemetry API schemas: a columnar JSON batch for ingest, and the downsampled window."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, Field, ValidationInfo, create_model, field_validator

from backend.core.schemas import InputSchema
from backend.telemetry.channels import CHANNEL_BY_NAME, DATA_CHANNELS
from backend.telemetry.codec import SampleBlock
from controller.protocol import TelemetryBatch
from controller.protocol.codec import unpack_channels

__all__ = [
    "MAX_BATCH_SAMPLES",
    "IngestRead",
    "TelemetryBatchIn",
    "TelemetryStatsRead",
    "WindowRead",
    "block_from_protocol",
]

MAX_BATCH_SAMPLES = 5000
_SAMPLES = Field(max_length=MAX_BATCH_SAMPLES)


_Column = Annotated[list[float | None], _SAMPLES]

TelemetryChannelsIn: type[InputSchema] = create_model(  # type: ignore[call-overload]
    "TelemetryChannelsIn",
    __base__=InputSchema,
    __doc__="Columns by channel name (SI; null = not measured); omitted channels are absent.",
    **{
        name: (
            _Column | None,
            Field(
                default=None,
                description=f"{CHANNEL_BY_NAME[name].description}, {CHANNEL_BY_NAME[name].unit}",
            ),
        )
        for name in DATA_CHANNELS
    },
)


class TelemetryBatchIn(InputSchema):
    """Samples ``seq_start .. seq_start + n - 1`` (n = len(t)) of a session, columnar.

    ``t``: seconds since the session start. ``channels``: name -> n values in SI (see
    ``GET /api/v1/telemetry/channels``); ``null`` means not measured. Channels may be omitted."""

    seq_start: Annotated[int, Field(ge=0, le=2**53)]
    t: Annotated[list[Annotated[float, Field(ge=-1.0, le=1e6)]], Field(min_length=1), _SAMPLES]
    channels: TelemetryChannelsIn = Field(default_factory=TelemetryChannelsIn)  # type: ignore[valid-type]

    @field_validator("channels")
    @classmethod
    def _lengths(cls, v: InputSchema, info: ValidationInfo) -> InputSchema:
        t = info.data.get("t")
        if t is not None:
            for name, values in v.model_dump(exclude_none=True).items():
                if len(values) != len(t):
                    raise ValueError(f"{name} has {len(values)} values, t has {len(t)}")
        return v

    def columns(self) -> dict[str, list[float | None]]:
        cols: dict[str, list[float | None]] = self.channels.model_dump(exclude_none=True)
        return cols

    def to_block(self) -> SampleBlock:
        n = len(self.t)
        values = {
            k: np.array([np.nan if x is None else x for x in v], dtype=np.float64)
            for k, v in self.columns().items()
        }
        return SampleBlock(np.arange(self.seq_start, self.seq_start + n), np.array(self.t), values)


def block_from_protocol(batch: TelemetryBatch) -> SampleBlock:
    """A wire :class:`controller.protocol.TelemetryBatch` (float32 columns) as a block."""
    cols = unpack_channels(batch)
    values = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items() if k != "t"}
    values = {k: v for k, v in values.items() if k in CHANNEL_BY_NAME}
    seq = np.arange(batch.seq_start, batch.seq_start + batch.n, dtype=np.int64)
    return SampleBlock(seq, np.asarray(cols["t"], dtype=np.float64), values)


class IngestRead(BaseModel):
    received: int
    stored: int
    duplicates: int = Field(description="Samples already stored (replays); dropped")
    chunks_created: int
    chunks_extended: int
    through_seq: int | None = Field(description="Every sample up to this seq is stored")
    max_seq: int | None


class SeriesRead(BaseModel):
    name: str
    unit: str
    t: list[float] = Field(description="Sample times, s since the session start")
    v: list[float] = Field(description="Values in SI (unit)")
    min: float | None = Field(description="Minimum over every sample of the window")
    max: float | None = Field(description="Maximum over every sample of the window")
    downsampled: bool


class WindowRead(BaseModel):
    t_from: float | None
    t_to: float | None
    samples: int = Field(description="Samples in the window before downsampling")
    max_points: int
    channels: list[SeriesRead]


class TelemetryStatsRead(BaseModel):
    chunks: int
    samples: int
    t_first: float | None
    t_last: float | None
    stored_bytes: int = Field(description="Encoded chunk bytes")
    bytes_per_sample: float | None


class ChannelRead(BaseModel):
    name: str
    unit: str
    quantum: float = Field(description="Storage resolution in the channel's unit")
    description: str


def channel_list() -> list[ChannelRead]:
    return [
        ChannelRead(
            name=k,
            unit=CHANNEL_BY_NAME[k].unit,
            quantum=CHANNEL_BY_NAME[k].quantum,
            description=CHANNEL_BY_NAME[k].description,
        )
        for k in DATA_CHANNELS
    ]
