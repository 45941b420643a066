"""Look-alikes and merge candidates: the places each room's model fits that are not the same
place (written by the merge job, read by lost-mode recognition), and the pairs of rooms a
recognition found to be one place (tried by the next merge pass).

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-24
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def _pair_columns() -> list[sa.Column[Any]]:
    fk = sa.ForeignKey("rooms.id", ondelete="CASCADE")
    return [
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("room_id", sa.Integer, fk, nullable=False, index=True),
        sa.Column("other_room_id", sa.Integer, sa.ForeignKey("rooms.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("tx", sa.Double, nullable=False),
        sa.Column("ty", sa.Double, nullable=False),
        sa.Column("ttheta", sa.Double, nullable=False),
    ]


def upgrade() -> None:
    op.create_table(
        "look_alikes",
        *_pair_columns(),
        sa.Column("share", sa.Double, nullable=False),
        sa.Column("found_at", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_table(
        "merge_candidates",
        *_pair_columns(),
        sa.Column("found_at", sa.DateTime(timezone=True), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("merge_candidates")
    op.drop_table("look_alikes")
