"""The dashboard's data: each scan keeps its decision's candidates, its discriminating places
and its processing time; every model change is recorded in ``room_versions``; the scans
list's filters get their indexes (newest first within each).

Revision ID: 0006
Revises: 0005
Create Date: 2027-02-10
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)
# (name, columns): one index led by each filter of the scans list, newest first within it,
# holding the other filters' columns (a combined filter is checked in the index, not row by
# row: on 50,000 scans a robot + outcome + hour page went from 0.5 s to 4 ms on SQLite); the
# robot and room ones replace 0001's single-column indexes
SCAN_INDEXES = (
    ("ix_scans_by_robot", ["robot_id", "id", "outcome", "room_id", "taken_at"]),
    ("ix_scans_by_outcome", ["outcome", "id", "robot_id", "room_id", "taken_at"]),
    ("ix_scans_by_room", ["room_id", "id", "robot_id", "outcome", "taken_at"]),
    ("ix_scans_by_taken_at", ["taken_at", "id", "robot_id", "outcome", "room_id"]),
)


def upgrade() -> None:
    with op.batch_alter_table("scans") as batch:
        batch.add_column(sa.Column("candidates", sa.Text, nullable=True))
        batch.add_column(sa.Column("discriminating", sa.LargeBinary, nullable=True))
        batch.add_column(sa.Column("latency_ms", sa.Double, nullable=True))
    op.drop_index("ix_scans_robot_id", table_name="scans")
    op.drop_index("ix_scans_room_id", table_name="scans")
    for name, columns in SCAN_INDEXES:
        op.create_index(name, "scans", columns)
    op.create_table(
        "room_versions",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "room_id", sa.Integer, sa.ForeignKey("rooms.id", ondelete="CASCADE"), nullable=False
        ),
        sa.Column("version", sa.Integer, nullable=False),
        sa.Column("at", TS, nullable=False),
        sa.Column("cause", sa.String(20), nullable=False),
        sa.Column("n_points", sa.Integer, nullable=False),
        sa.Column("total_weight", sa.Double, nullable=False),
        sa.Column("scan_ids", sa.Text, nullable=False),
        sa.Column("other_room_id", sa.Integer, nullable=True),
        sa.Column("pruned_points", sa.Integer, nullable=True),
    )
    op.create_index("ix_room_versions_room_id_id", "room_versions", ["room_id", "id"])


def downgrade() -> None:
    op.drop_index("ix_room_versions_room_id_id", table_name="room_versions")
    op.drop_table("room_versions")
    for name, _ in SCAN_INDEXES:
        op.drop_index(name, table_name="scans")
    op.create_index("ix_scans_robot_id", "scans", ["robot_id"])
    op.create_index("ix_scans_room_id", "scans", ["room_id"])
    with op.batch_alter_table("scans") as batch:
        batch.drop_column("latency_ms")
        batch.drop_column("discriminating")
        batch.drop_column("candidates")
