"""clinic visits: subjects' details, each profile version's visit date and note, recordings by visit

Revision ID: 0004_clinic_visits
Revises: 0003
Create Date: 2026-12-21 00:00:00

Self-contained: it only adds columns (and fills them for rows stored before), so it can be re-chained after
any other revision that does not touch these columns.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004_clinic_visits"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("subjects", schema=None) as batch_op:
        batch_op.add_column(sa.Column("date_of_birth", sa.Date(), nullable=True))
        batch_op.add_column(sa.Column("age_years", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("sex", sa.String(length=16), nullable=True))
        batch_op.add_column(sa.Column("height_m", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("mass_kg", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("updated_at", sa.DateTime(), nullable=True))
    with op.batch_alter_table("profiles", schema=None) as batch_op:
        batch_op.add_column(sa.Column("visit_date", sa.Date(), nullable=True))
        batch_op.add_column(sa.Column("note", sa.Text(), nullable=True))
    # A profile stored before was measured the day it was stored.
    op.execute("UPDATE profiles SET visit_date = DATE(created_at) WHERE visit_date IS NULL")
    with op.batch_alter_table("profiles", schema=None) as batch_op:
        batch_op.alter_column("visit_date", existing_type=sa.Date(), nullable=False)
    with op.batch_alter_table("recordings", schema=None) as batch_op:
        batch_op.add_column(sa.Column("profile_id", sa.Integer(), nullable=True))
        batch_op.create_index(batch_op.f("ix_recordings_profile_id"), ["profile_id"], unique=False)
        batch_op.create_foreign_key(
            batch_op.f("fk_recordings_profile_id_profiles"), "profiles", ["profile_id"], ["id"], ondelete="SET NULL"
        )
    # A recording stored before belongs to the visit whose profile was current when it was uploaded.
    op.execute(
        "UPDATE recordings SET profile_id = (SELECT p.id FROM profiles p WHERE p.subject_id = recordings.subject_id"
        " AND p.created_at <= recordings.created_at ORDER BY p.version DESC LIMIT 1) WHERE profile_id IS NULL"
    )
    op.execute(
        "UPDATE recordings SET profile_id = (SELECT p.id FROM profiles p WHERE p.subject_id = recordings.subject_id"
        " ORDER BY p.version LIMIT 1) WHERE profile_id IS NULL"
    )


def downgrade() -> None:
    with op.batch_alter_table("recordings", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("fk_recordings_profile_id_profiles"), type_="foreignkey")
        batch_op.drop_index(batch_op.f("ix_recordings_profile_id"))
        batch_op.drop_column("profile_id")
    with op.batch_alter_table("profiles", schema=None) as batch_op:
        batch_op.drop_column("note")
        batch_op.drop_column("visit_date")
    with op.batch_alter_table("subjects", schema=None) as batch_op:
        for column in ("updated_at", "mass_kg", "height_m", "sex", "age_years", "date_of_birth"):
            batch_op.drop_column(column)
