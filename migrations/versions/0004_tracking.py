"""Tracking: edges carry the transform between their rooms' frames; robots carry their
hypotheses and their last scan; scans waiting for confirmation are marked pending.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("edges") as batch:
        # a_from_b: maps points of room b's frame into room a's (a < b); null: not measured
        batch.add_column(sa.Column("tx", sa.Double, nullable=True))
        batch.add_column(sa.Column("ty", sa.Double, nullable=True))
        batch.add_column(sa.Column("ttheta", sa.Double, nullable=True))
        batch.add_column(sa.Column("sigma_m", sa.Double, nullable=True))
        batch.add_column(sa.Column("sigma_rad", sa.Double, nullable=True))
        batch.add_column(
            sa.Column("observations", sa.Integer, nullable=False, server_default="0")
        )
        batch.add_column(
            sa.Column("disagreements", sa.Integer, nullable=False, server_default="0")
        )
    with op.batch_alter_table("robots") as batch:
        batch.add_column(sa.Column("track", sa.Text, nullable=True))
        batch.add_column(sa.Column("last_cells", sa.LargeBinary, nullable=True))
        batch.add_column(sa.Column("last_taken_at", sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table("scans") as batch:
        batch.add_column(sa.Column("merge_state", sa.String(12), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("scans") as batch:
        batch.drop_column("merge_state")
    with op.batch_alter_table("robots") as batch:
        batch.drop_column("last_taken_at")
        batch.drop_column("last_cells")
        batch.drop_column("track")
    with op.batch_alter_table("edges") as batch:
        for name in ("disagreements", "observations", "sigma_rad", "sigma_m", "ttheta", "ty", "tx"):
            batch.drop_column(name)
