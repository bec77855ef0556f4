"""Request and response bodies (those of jobs: app/jobs/schemas.py). Every number is range-checked and finite;
descriptions state the ranges."""

from __future__ import annotations

from datetime import date, datetime
from typing import Annotated, Any, Generic, Literal, TypeVar

import annotated_types
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    computed_field,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo

from engine.sim.profiles import MuscleProfile

T = TypeVar("T")
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=200)]
CONTROLLER_NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$"


def field_bounds(field: FieldInfo) -> tuple[float | None, float | None]:
    """A field's (lowest, highest) allowed value; None where it has no such bound."""
    lo = hi = None
    for item in field.metadata:
        if isinstance(item, annotated_types.Ge | annotated_types.Gt):
            lo = getattr(item, "ge", getattr(item, "gt", None))
        if isinstance(item, annotated_types.Le | annotated_types.Lt):
            hi = getattr(item, "le", getattr(item, "lt", None))
    return lo, hi


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


# ---- subjects and profiles -------------------------------------------------------------------------------


SEXES = ("female", "male", "other")
AGE_RANGE = (0, 120)
HEIGHT_RANGE_M = (0.5, 2.5)
MASS_RANGE_KG = (10.0, 300.0)
EARLIEST_BIRTH = date(1900, 1, 1)
Notes = Annotated[str, Field(max_length=10_000)]


def today() -> date:
    return datetime.now().date()


class SubjectDetails(Strict):
    """Who the subject is: each field optional; the date of birth or the age, not both."""

    date_of_birth: date | None = Field(None, description=f"from {EARLIEST_BIRTH.isoformat()} to today")
    age_years: int | None = Field(
        None, ge=AGE_RANGE[0], le=AGE_RANGE[1], description=f"whole years, in [{AGE_RANGE[0]}, {AGE_RANGE[1]}]"
    )
    sex: Literal[SEXES] | None = Field(None, description=", ".join(SEXES))  # type: ignore[valid-type]
    height_m: float | None = Field(
        None, ge=HEIGHT_RANGE_M[0], le=HEIGHT_RANGE_M[1], allow_inf_nan=False, description="m, in [0.5, 2.5]"
    )
    mass_kg: float | None = Field(
        None, ge=MASS_RANGE_KG[0], le=MASS_RANGE_KG[1], allow_inf_nan=False, description="kg, in [10, 300]"
    )

    @field_validator("date_of_birth")
    @classmethod
    def _born(cls, value: date | None) -> date | None:
        if value is not None and not EARLIEST_BIRTH <= value <= today():
            raise ValueError(f"must be from {EARLIEST_BIRTH.isoformat()} to today")
        return value

    @model_validator(mode="after")
    def _birth_or_age(self) -> SubjectDetails:
        if self.date_of_birth is not None and self.age_years is not None:
            raise ValueError("give date_of_birth or age_years, not both")
        return self


class VisitFields(Strict):
    visit_date: date | None = Field(None, description="the day the profile was measured (default today)")
    visit_note: Notes | None = Field(None, description="what was seen or measured at the visit")


class SubjectCreate(SubjectDetails, VisitFields):
    label: Name = Field(description="the clinic's own identifier for the subject (1 to 200 characters)")
    notes: Notes | None = None
    profile: MuscleProfile = Field(default_factory=MuscleProfile)


class SubjectUpdate(SubjectDetails):
    label: Name | None = None
    notes: Notes | None = None


class ProfileCreate(VisitFields):
    """A new profile version: the profile measured at a visit."""

    profile: MuscleProfile


class ProfilePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    version: int
    profile: MuscleProfile = Field(validation_alias="data")
    digest: str
    visit_date: date
    note: str | None
    created_at: datetime

    @computed_field
    @property
    def healthy(self) -> bool:
        return self.profile.is_healthy()


class SubjectPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    label: str
    notes: str | None
    date_of_birth: date | None
    age_years: int | None
    sex: str | None
    height_m: float | None
    mass_kg: float | None
    created_at: datetime
    updated_at: datetime | None
    profile: ProfilePublic = Field(validation_alias="current_profile")


# ---- controllers ------------------------------------------------------------------------------------------


class ControllerPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    sha256: str
    shipped: bool
    metadata: dict[str, Any] = Field(validation_alias="metadata_json")
    created_at: datetime


# ---- regions and margins ----------------------------------------------------------------------------------


class RegionSummary(BaseModel):
    id: int
    subject_id: int | None
    profile_version: int | None
    controller: str
    strategy: str
    is_reference: bool
    job_id: int | None
    created_at: datetime
    pbr_area: float | None
    br_area: float | None
    links: dict[str, str]


class ClinicalSummary(BaseModel):
    """A region's PBR against a healthy reference (engine/region/summary.py); figures None without one."""

    reference_status: Literal["matched", "pending", "missing"] = Field(
        description="matched: a healthy reference with the same strategy, trials and seed; pending: its job is queued"
    )
    reference_id: int | None
    reference_trials: int | None
    pending_job_id: int | None
    note: str = Field(description="why the reference used is not a fair one, when it is not matched")
    area_pct_of_reference: float | None = Field(None, description="PBR area, % of the reference's")
    area: float | None = Field(None, description="m * m/s")
    reference_area: float | None = None
    reading: str | None = None
    limiting_figure: str | None = Field(
        None, description="the share the reading follows: area, forward or backward reach"
    )
    limiting_pct_of_reference: float | None = Field(None, description="that share, % of the reference's")
    thresholds: str | None = None
    reach: dict[str, float] | None = Field(None, description="zero-velocity reach: cm and share of foot length")
    reference_reach: dict[str, float] | None = None
    foot_length_cm: float | None = None
    lost: dict[str, float] | None = Field(None, description="reference area missing from the region, % of it")
    text: str | None = None
    caveats: list[str] = []


class RegionPublic(RegionSummary):
    polygons: dict[str, Any]
    figures: dict[str, Any]
    provenance: dict[str, Any]
    summary: ClinicalSummary | None = None


class AreaComparison(BaseModel):
    polygon: str
    area_a: float
    area_b: float
    intersection_area: float
    iou: float | None
    a_exceeds_b_area: float = Field(description="area inside region a and outside b")
    b_exceeds_a_area: float = Field(description="area inside region b and outside a")


class RegionComparison(BaseModel):
    a: RegionSummary
    b: RegionSummary
    area_units: str = "m * m/s in the (x, v) plane"
    comparisons: list[AreaComparison]


State = tuple[FiniteFloat, FiniteFloat]


class Trajectory(Strict):
    time: list[FiniteFloat] = Field(min_length=1, description="s, non-decreasing")
    com_x: list[FiniteFloat] = Field(min_length=1, description="COM x relative to the ankle (m)")
    com_v: list[FiniteFloat] = Field(min_length=1, description="COM velocity (m/s)")

    @model_validator(mode="after")
    def _same_length_and_ordered(self) -> Trajectory:
        if not len(self.time) == len(self.com_x) == len(self.com_v):
            raise ValueError("time, com_x and com_v must have the same length")
        if any(b < a for a, b in zip(self.time, self.time[1:], strict=False)):
            raise ValueError("time must be non-decreasing")
        return self


class MarginsRequest(Strict):
    states: list[State] | None = Field(None, min_length=1, description="[[x m, v m/s], ...]")
    trajectory: Trajectory | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> MarginsRequest:
        if (self.states is None) == (self.trajectory is None):
            raise ValueError("give exactly one of 'states' or 'trajectory'")
        return self


class MarginsResponse(BaseModel):
    region_id: int
    count: int
    omega_per_s: float
    states: dict[str, list[Any]] = Field(
        description="per state, in request order: x_m, v_m_s, recoverable, margin_m, xcom_m, mos_toe_m, "
        "mos_heel_m, inside_lip"
    )
    trajectory_summary: dict[str, Any] | None = None
