"""Parameter sets: what each drive-file parameter choice of the run form resolves to."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import SessionDep
from backend.services.parameter_sets import list_choices

router = APIRouter(prefix="/api", tags=["setups"])


@router.get("/parameter-sets", summary="Every drive-file parameter choice (default, presets, "
            "stored sets) with the key of the parameters it resolves to")
def parameter_sets(s: SessionDep) -> list[dict]:
    """Choices with the same ``key`` are the same parameters: queue them once."""
    return list_choices(s)
