"""roomrec's Alembic migrations (the only thing that changes the database schema).

This folder is the package ``roomrec_migrations`` (through the ``roomrec_migrations`` link
beside it in the repository, and under that name in the wheel), so that ``service.db``
finds it with ``importlib.resources`` wherever roomrec is installed.
"""
