"""Robots: odometry travel since the robot's pose was last fixed by a recognition.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.add_column(
            sa.Column("pose_travel_m", sa.Double, nullable=False, server_default="0")
        )


def downgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.drop_column("pose_travel_m")
