"""Duty-cycle schedules (events × repeats), stored like the other setups: ``POST
/api/schedules`` (application/toml or its JSON form) → 201, list, get, edit (a new version
once a comparison has used it). The comparison that applies them is ``GET /api/compare``
(``backend.services.compare``)."""

from __future__ import annotations

from backend.api.setups import make_router

router = make_router("schedules", "schedule", "schedule")
