"""service hardening: roles, clinic-owned controllers, dashboard sessions, live workers, stored margin grids

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-21 00:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.add_column(sa.Column("role", sa.String(length=16), server_default="clinician", nullable=False))
    # Every user so far could do everything: they stay admins; new users are clinicians unless made admins.
    op.execute("UPDATE users SET role = 'admin'")

    with op.batch_alter_table("controllers", schema=None) as batch_op:
        batch_op.add_column(sa.Column("clinic_id", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("status", sa.String(length=16), server_default="ready", nullable=False))
        batch_op.add_column(sa.Column("job_id", sa.Integer(), nullable=True))
        batch_op.drop_constraint("uq_controllers_name", type_="unique")
        batch_op.create_foreign_key(
            batch_op.f("fk_controllers_clinic_id_clinics"), "clinics", ["clinic_id"], ["id"], ondelete="CASCADE"
        )
        batch_op.create_foreign_key(
            batch_op.f("fk_controllers_job_id_jobs"), "jobs", ["job_id"], ["id"], ondelete="SET NULL"
        )
        batch_op.create_index(batch_op.f("ix_controllers_clinic_id"), ["clinic_id"], unique=False)
    op.create_index(
        "uq_controllers_owner_name", "controllers", [sa.text("coalesce(clinic_id, 0)"), "name"], unique=True
    )

    op.create_table(
        "dashboard_sessions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("token_sha256", sa.String(length=64), nullable=False),
        sa.Column("csrf_token", sa.String(length=64), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("api_key_id", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("expires_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(
            ["api_key_id"], ["api_keys.id"], name=op.f("fk_dashboard_sessions_api_key_id_api_keys"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"], name=op.f("fk_dashboard_sessions_user_id_users"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_dashboard_sessions")),
        sa.UniqueConstraint("token_sha256", name=op.f("uq_dashboard_sessions_token_sha256")),
    )
    with op.batch_alter_table("dashboard_sessions", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_dashboard_sessions_api_key_id"), ["api_key_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_dashboard_sessions_user_id"), ["user_id"], unique=False)

    op.create_table(
        "workers",
        sa.Column("id", sa.String(length=200), nullable=False),
        sa.Column("host", sa.String(length=200), nullable=False),
        sa.Column("pid", sa.Integer(), nullable=False),
        sa.Column("job_id", sa.Integer(), nullable=True),
        sa.Column("started_at", sa.DateTime(), nullable=False),
        sa.Column("seen_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_workers")),
    )
    op.create_table(
        "margin_grids",
        sa.Column("region_id", sa.Integer(), nullable=False),
        sa.Column("omega", sa.Float(), nullable=False),
        sa.Column("origin_x", sa.Float(), nullable=False),
        sa.Column("origin_y", sa.Float(), nullable=False),
        sa.Column("cell", sa.Float(), nullable=False),
        sa.Column("nx", sa.Integer(), nullable=False),
        sa.Column("ny", sa.Integer(), nullable=False),
        sa.Column("grid", sa.LargeBinary(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(
            ["region_id"], ["regions.id"], name=op.f("fk_margin_grids_region_id_regions"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("region_id", name=op.f("pk_margin_grids")),
    )


def downgrade() -> None:
    op.drop_table("margin_grids")
    op.drop_table("workers")
    with op.batch_alter_table("dashboard_sessions", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_dashboard_sessions_user_id"))
        batch_op.drop_index(batch_op.f("ix_dashboard_sessions_api_key_id"))
    op.drop_table("dashboard_sessions")
    op.drop_index("uq_controllers_owner_name", table_name="controllers")
    # Trained controllers of different clinics may share a name: keep the oldest of each, as before 0003.
    op.execute("DELETE FROM controllers WHERE id NOT IN (SELECT min(id) FROM controllers GROUP BY name)")
    with op.batch_alter_table("controllers", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_controllers_clinic_id"))
        batch_op.drop_constraint(batch_op.f("fk_controllers_job_id_jobs"), type_="foreignkey")
        batch_op.drop_constraint(batch_op.f("fk_controllers_clinic_id_clinics"), type_="foreignkey")
        batch_op.create_unique_constraint("uq_controllers_name", ["name"])
        batch_op.drop_column("job_id")
        batch_op.drop_column("status")
        batch_op.drop_column("clinic_id")
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.drop_column("role")
