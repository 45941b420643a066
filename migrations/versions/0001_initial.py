"""Initial schema: rooms, scans, robots, map edges, annotations, merges, jobs.

Revision ID: 0001
Revises:
Create Date: 2026-12-13
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "rooms",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("name", sa.String(200)),
        sa.Column("version", sa.Integer, nullable=False),
        sa.Column("origin_scan_id", sa.Integer),
        sa.Column(
            "merged_into", sa.Integer, sa.ForeignKey("rooms.id", ondelete="SET NULL"), index=True
        ),
        sa.Column("n_points", sa.Integer, nullable=False),
        sa.Column("uses", sa.Integer, nullable=False),
        sa.Column("cell_size_m", sa.Double, nullable=False),
        sa.Column("points_xy", sa.LargeBinary, nullable=False),
        sa.Column("weights", sa.LargeBinary, nullable=False),
        sa.Column("last_seen_s", sa.LargeBinary, nullable=False),
        sa.Column("sightings", sa.LargeBinary, nullable=False),
        sa.Column("created_at", TS, nullable=False),
        sa.Column("updated_at", TS, nullable=False),
    )
    op.create_table(
        "scans",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("robot_id", sa.String(200), nullable=False, index=True),
        sa.Column("taken_at", TS, nullable=False),
        sa.Column("received_at", TS, nullable=False),
        sa.Column("mode", sa.String(20), nullable=False),
        sa.Column("hint", sa.String(40), nullable=False),
        sa.Column("feature_kind", sa.String(10), nullable=False),
        sa.Column("n_features", sa.Integer, nullable=False),
        sa.Column("features", sa.LargeBinary, nullable=False),
        sa.Column("outcome", sa.String(20)),
        sa.Column("searched", sa.String(10)),
        sa.Column(
            "room_id", sa.Integer, sa.ForeignKey("rooms.id", ondelete="SET NULL"), index=True
        ),
        sa.Column("pose_x", sa.Double),
        sa.Column("pose_y", sa.Double),
        sa.Column("pose_theta", sa.Double),
        sa.Column("matched_fraction", sa.Double),
        sa.Column("matched_points", sa.Integer),
        sa.Column("data_points", sa.Integer),
        sa.Column("variance", sa.Double),
        sa.Column("processed_at", TS),
    )
    op.create_table(
        "scan_images",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "scan_id",
            sa.Integer,
            sa.ForeignKey("scans.id", ondelete="CASCADE"),
            nullable=False,
            index=True,
        ),
        sa.Column("part", sa.String(200), nullable=False),
        sa.Column("data", sa.LargeBinary, nullable=False),
    )
    op.create_table(
        "robots",
        sa.Column("robot_id", sa.String(200), primary_key=True),
        sa.Column("room_id", sa.Integer, sa.ForeignKey("rooms.id", ondelete="SET NULL")),
        sa.Column("pose_x", sa.Double),
        sa.Column("pose_y", sa.Double),
        sa.Column("pose_theta", sa.Double),
        sa.Column("last_scan_id", sa.Integer, sa.ForeignKey("scans.id", ondelete="SET NULL")),
        sa.Column("updated_at", TS, nullable=False),
    )
    op.create_table(
        "edges",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "a",
            sa.Integer,
            sa.ForeignKey("rooms.id", ondelete="CASCADE"),
            nullable=False,
            index=True,
        ),
        sa.Column(
            "b",
            sa.Integer,
            sa.ForeignKey("rooms.id", ondelete="CASCADE"),
            nullable=False,
            index=True,
        ),
        sa.Column("kind", sa.String(50), nullable=False),
        sa.Column("traversals", sa.Integer, nullable=False),
        sa.Column("created_at", TS, nullable=False),
        sa.Column("updated_at", TS, nullable=False),
        sa.UniqueConstraint("a", "b", "kind", name="uq_edges_a_b_kind"),
    )
    op.create_table(
        "annotations",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "room_id",
            sa.Integer,
            sa.ForeignKey("rooms.id", ondelete="CASCADE"),
            nullable=False,
            index=True,
        ),
        sa.Column("kind", sa.String(50), nullable=False),
        sa.Column("label", sa.String(200), nullable=False),
        sa.Column("x", sa.Double, nullable=False),
        sa.Column("y", sa.Double, nullable=False),
        sa.Column("created_at", TS, nullable=False),
    )
    op.create_table(
        "merges",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column(
            "survivor_id",
            sa.Integer,
            sa.ForeignKey("rooms.id", ondelete="CASCADE"),
            nullable=False,
            index=True,
        ),
        sa.Column(
            "absorbed_id",
            sa.Integer,
            sa.ForeignKey("rooms.id", ondelete="CASCADE"),
            nullable=False,
            index=True,
        ),
        sa.Column("survivor_origin_scan_id", sa.Integer),
        sa.Column("absorbed_origin_scan_id", sa.Integer),
        sa.Column("tx", sa.Double, nullable=False),
        sa.Column("ty", sa.Double, nullable=False),
        sa.Column("ttheta", sa.Double, nullable=False),
        sa.Column("at", TS, nullable=False),
    )
    op.create_table(
        "job_runs",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("job", sa.String(50), nullable=False, index=True),
        sa.Column("holder", sa.String(100), nullable=False),
        sa.Column("trigger", sa.String(20), nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("detail", sa.Text, nullable=False),
        sa.Column("started_at", TS, nullable=False),
        sa.Column("finished_at", TS, nullable=False),
    )
    op.create_table(
        "job_leases",
        sa.Column("name", sa.String(50), primary_key=True),
        sa.Column("holder", sa.String(100), nullable=False),
        sa.Column("expires_at", TS, nullable=False),
    )


def downgrade() -> None:
    for table in (
        "job_leases",
        "job_runs",
        "merges",
        "annotations",
        "edges",
        "robots",
        "scan_images",
        "scans",
        "rooms",
    ):
        op.drop_table(table)
