"""Event checks: quality flags, and channel maps saved as new vehicle versions."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from pydantic import BaseModel, ConfigDict, Field

from backend.api.deps import SessionDep, SettingsDep, get_or_404
from backend.models import Event, Setup
from backend.services.event_checks import event_quality, mapping_proposal, save_mapping
from backend.services.setups import setup_dict
from backend.validation import BodyId, IdPath, IdQuery, StrictJSONRoute, check_text
from vmast.errors import InputError

router = APIRouter(prefix="/api/events", tags=["events"], route_class=StrictJSONRoute)


class AccelerometerMap(BaseModel):
    model_config = ConfigDict(extra="forbid")
    channels: tuple[str, str, str] = Field(description="channel ids for x, y, z")
    polarity: tuple[int, int, int] = (1, 1, 1)
    units: tuple[str, str, str] | None = Field(None, description="g, m/s^2 or mm/s^2 each")


class MappingRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    vehicle_id: BodyId = Field(description="vehicle setup whose geometry the new version keeps")
    accelerometers: dict[str, AccelerometerMap]
    name: str | None = Field(None, description="name of the new vehicle version")


def _vehicle(s, vehicle_id: int | None) -> Setup | None:
    if vehicle_id is None:
        return None
    row = get_or_404(s, Setup, vehicle_id, "vehicle")
    if row.kind != "vehicle":
        raise InputError(f"vehicle_id = {vehicle_id}: setup {vehicle_id} is a {row.kind}, "
                         "not a vehicle")
    return row


@router.get("/{event_id}/quality", summary="Quality flags of an event's channels")
def quality(event_id: IdPath, settings: SettingsDep, s: SessionDep) -> dict[str, Any]:
    """Spikes, drop-outs, clipping, offset jumps, drift, non-finite samples: per flag the
    channel, ``start_s``/``end_s`` [s], ``kind``, ``size`` [channel units], ``detail``."""
    ev = get_or_404(s, Event, event_id, "event")
    out = event_quality(settings, s, ev)
    s.commit()
    return out


@router.get("/{event_id}/mapping", summary="The event's channels and a suggested channel map")
def get_mapping(event_id: IdPath, s: SessionDep,
                vehicle_id: Annotated[IdQuery | None, Query(description="vehicle setup")] = None
                ) -> dict[str, Any]:
    ev = get_or_404(s, Event, event_id, "event")
    return mapping_proposal(s, ev, _vehicle(s, vehicle_id))


@router.post("/{event_id}/mapping", status_code=201,
             summary="Save a channel map as a new version of a vehicle setup")
def post_mapping(event_id: IdPath, body: MappingRequest, s: SessionDep) -> dict[str, Any]:
    check_text(body.name, "name")
    ev = get_or_404(s, Event, event_id, "event")
    vehicle = _vehicle(s, body.vehicle_id)
    assert vehicle is not None
    acc = {k: v.model_dump(exclude_none=True) for k, v in body.accelerometers.items()}
    row = save_mapping(s, ev, vehicle, acc, name=body.name)
    s.commit()
    return setup_dict(row)
