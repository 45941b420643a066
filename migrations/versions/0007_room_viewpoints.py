"""Rooms: where each model's scans were taken (its viewpoints, room frame), for the
viewpoint-aware share of ``decide``. Rooms stored before keep a null: they are scored against
all the data, as before.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-24
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("rooms") as batch:
        batch.add_column(sa.Column("viewpoints_xy", sa.LargeBinary, nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("rooms") as batch:
        batch.drop_column("viewpoints_xy")
