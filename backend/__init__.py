"""The VMAST service: FastAPI API, SQLAlchemy persistence and the job services.

Layers: ``backend.api`` validates and authorises, ``backend.services`` orchestrates the
numerical core (``vmast``), ``backend.models`` persists. Nothing is built at import time:
``backend.settings.get_settings()`` and ``backend.app.create_app()`` are factories.
"""
