"""The committed contract matches the app; the web layer stays free of torch; deployment files
say what they claim (no Docker engine here, so the compose file is checked by parsing it)."""

from __future__ import annotations

from pathlib import Path

import yaml

from app.openapi_export import dump, openapi_document
from tests.imports import modules_loaded

ROOT = Path(__file__).resolve().parents[2]


def test_openapi_yaml_is_current() -> None:
    committed = (ROOT / "openapi.yaml").read_text()
    assert committed == dump(openapi_document()), (
        "openapi.yaml drifted from the app: run `python -m app.openapi_export > openapi.yaml`"
    )


def test_every_error_response_uses_the_error_schema() -> None:
    doc = openapi_document()
    for path, item in doc["paths"].items():
        for method, op in item.items():
            for status, resp in op["responses"].items():
                if status.startswith("4") or status == "500":
                    schema = resp["content"]["application/json"]["schema"]
                    assert schema == {"$ref": "#/components/schemas/Error"}, (path, method)
    assert doc["components"]["schemas"]["Error"]["required"] == ["error", "detail"]


def test_web_layer_never_imports_torch() -> None:
    code = ("import tempfile; from pathlib import Path;"
            "from app.main import create_app; from app.runtime import Runtime;"
            "from app.settings import Settings; import app.services.job_handlers;"
            "import workers.celery_app;"
            "create_app(Runtime(Settings(data_dir=Path(tempfile.mkdtemp()))))")
    assert modules_loaded(code, ("torch", "anny", "warp")) == []


def test_clothlayer_cli_serve_imports_no_service_code_at_module_level() -> None:
    assert modules_loaded("import clothlayer.cli_serve",
                          ("fastapi", "sqlalchemy", "celery", "app")) == []


def test_docker_compose_describes_production() -> None:
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert {"api", "worker", "redis", "postgres"} <= set(services)
    for name in ("api", "worker", "redis", "postgres"):
        assert "healthcheck" in services[name], name
    for name in ("api", "worker"):
        env = services[name]["environment"]
        assert env["CLOTHLAYER_DATABASE_URL"].startswith("postgresql")
        assert env["CLOTHLAYER_BROKER_URL"].startswith("redis://")
        assert env["CLOTHLAYER_ENVIRONMENT"] == "production"
        assert any(str(v).startswith("store:") for v in services[name]["volumes"])
    assert "celery" in " ".join(services["worker"]["command"])
    assert set(compose["volumes"]) >= {"store", "pgdata"}
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "torch==2.13.0" in dockerfile or "pip install" in dockerfile
    assert "HEALTHCHECK" in dockerfile


def test_migrations_match_the_models() -> None:
    """Autogenerate finds nothing to add: the migrations describe the tables."""
    import tempfile

    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from app.db import Base, make_engine
    from app.migrate import upgrade

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/m.sqlite"
        upgrade(url)
        engine = make_engine(url)
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        engine.dispose()
    assert diff == []


def test_training_config_schema_lists_every_training_option() -> None:
    """The API's typed training config (with its ranges) and the core's TrainingConfig agree:
    a new core option must get its documented range in app/schemas.py."""
    import dataclasses

    from app.schemas import TrainingConfigIn
    from clothlayer.training import TrainingConfig

    assert set(TrainingConfigIn.model_fields) == {f.name for f in dataclasses.fields(
        TrainingConfig)}
