from __future__ import annotations

from fastapi import APIRouter, status

from app.api.deps import CurrentAdmin, CurrentPrincipal, SessionDep, SettingsDep
from app.schemas import KeyCreate, KeyCreated, KeyRead, StudioCreate, StudioRead, WhoAmI
from app.services import auth

router = APIRouter(tags=["studios"])


@router.get("/v1/me", response_model=WhoAmI)
def whoami(principal: CurrentPrincipal) -> WhoAmI:
    return WhoAmI(key_id=principal.key_id, studio_id=principal.studio_id, role=principal.role)


@router.post("/v1/studios", response_model=StudioRead, status_code=status.HTTP_201_CREATED)
def create_studio(body: StudioCreate, session: SessionDep, admin: CurrentAdmin) -> StudioRead:
    return StudioRead.model_validate(auth.create_studio(session, admin, body.name))


@router.get("/v1/studios", response_model=list[StudioRead])
def list_studios(session: SessionDep, principal: CurrentPrincipal) -> list[StudioRead]:
    return [StudioRead.model_validate(s) for s in auth.list_studios(session, principal)]


@router.get("/v1/studios/{studio_id}", response_model=StudioRead)
def get_studio(studio_id: str, session: SessionDep, principal: CurrentPrincipal) -> StudioRead:
    return StudioRead.model_validate(auth.get_studio(session, principal, studio_id))


@router.post("/v1/studios/{studio_id}/keys", response_model=KeyCreated,
             status_code=status.HTTP_201_CREATED)
def create_key(studio_id: str, body: KeyCreate, session: SessionDep, settings: SettingsDep,
               principal: CurrentPrincipal) -> KeyCreated:
    issued = auth.create_key(session, principal, studio_id=studio_id, role=body.role,
                             name=body.name, pepper=settings.secret_key)
    return KeyCreated(**KeyRead.model_validate(issued.key).model_dump(), key=issued.secret)


@router.get("/v1/keys", response_model=list[KeyRead])
def list_keys(session: SessionDep, principal: CurrentPrincipal) -> list[KeyRead]:
    return [KeyRead.model_validate(k) for k in auth.list_keys(session, principal)]


@router.delete("/v1/keys/{key_id}", response_model=KeyRead)
def revoke_key(key_id: str, session: SessionDep, principal: CurrentPrincipal) -> KeyRead:
    return KeyRead.model_validate(auth.revoke_key(session, principal, key_id))
