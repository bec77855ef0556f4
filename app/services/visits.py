"""A subject's visits: each profile version with its date, the regions computed for it, the recordings made
at it; the figures of each visit's newest region over time and the change from one visit to the next."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models.recordings import Recording
from app.models.schemas import ClinicalSummary
from app.models.tables import Profile, Region, Subject
from app.services import regions as views
from app.services.recordings import store
from engine.sim.profiles import MuscleProfile


@dataclass
class Visit:
    profile: Profile
    regions: list[Region] = field(default_factory=list)  # oldest first
    recordings: list[Recording] = field(default_factory=list)  # oldest first
    summaries: dict[int, ClinicalSummary] = field(default_factory=dict)  # region id -> its reading

    @property
    def version(self) -> int:
        return self.profile.version

    @property
    def date(self) -> date:
        return self.profile.visit_date

    @property
    def muscle_profile(self) -> MuscleProfile:
        return MuscleProfile.model_validate(self.profile.data)

    @property
    def newest_region(self) -> Region | None:
        return self.regions[-1] if self.regions else None

    @property
    def summary(self) -> ClinicalSummary | None:
        """The reading of the visit's newest region."""
        region = self.newest_region
        return self.summaries.get(region.id) if region is not None else None


def subject_visits(session: Session, subject: Subject, with_traces: bool = False) -> list[Visit]:
    """The subject's visits, oldest first, with their regions, readings and recordings."""
    visits = {p.id: Visit(p) for p in subject.profiles}
    regions = session.scalars(
        select(Region).where(Region.subject_id == subject.id, Region.clinic_id == subject.clinic_id).order_by(Region.id)
    )
    for region in regions:
        if region.profile_id in visits:
            visit = visits[region.profile_id]
            visit.regions.append(region)
            visit.summaries[region.id] = views.region_summary(session, region)
    rows, _ = store.list_recordings(session, subject.clinic_id, subject.id, 10_000, 0, with_traces=with_traces)
    newest_profile = subject.profiles[-1].id if subject.profiles else None
    for row in reversed(rows):  # oldest first
        visit_id = row.profile_id if row.profile_id in visits else newest_profile
        if visit_id is not None:
            visits[visit_id].recordings.append(row)
    return sorted(visits.values(), key=lambda v: (v.date, v.version))


def visit_of(visits: list[Visit], version: int) -> Visit | None:
    return next((v for v in visits if v.version == version), None)


def previous_visit(visits: list[Visit], visit: Visit) -> Visit | None:
    """The latest visit before this one that has a region (the one to compare with)."""
    earlier = [v for v in visits[: visits.index(visit)] if v.newest_region is not None]
    return earlier[-1] if earlier else None


def timeline(visits: list[Visit]) -> list[dict]:
    """Per visit with a read region: its date, version, region and the figures plotted over time."""
    points = []
    for visit in visits:
        s = visit.summary
        if s is None or s.text is None or s.reach is None:
            continue
        points.append(
            {
                "date": visit.date.isoformat(),
                "version": visit.version,
                "region_id": visit.newest_region.id,
                "area_pct": s.area_pct_of_reference,
                "forward_cm": s.reach["forward_cm"],
                "backward_cm": s.reach["backward_cm"],
                "reading": s.reading,
                "matched": s.reference_status == "matched",
            }
        )
    return points


def change(previous: Visit | None, current: Visit) -> dict | None:
    """The current visit's figures less the previous visit's (percentage points and cm); None without both."""
    if previous is None:
        return None
    a, b = previous.summary, current.summary
    if a is None or b is None or a.text is None or b.text is None or a.reach is None or b.reach is None:
        return None
    return {
        "previous_version": previous.version,
        "previous_date": previous.date.isoformat(),
        "previous_region_id": previous.newest_region.id,
        "area_pct_points": b.area_pct_of_reference - a.area_pct_of_reference,
        "forward_cm": b.reach["forward_cm"] - a.reach["forward_cm"],
        "backward_cm": b.reach["backward_cm"] - a.reach["backward_cm"],
        "previous_reading": a.reading,
        "reading": b.reading,
        "both_matched": a.reference_status == b.reference_status == "matched",
    }


def recording_margins(visit: Visit) -> list[dict]:
    """Each recording of the visit with its margins (per COM method) against the visit's newest region."""
    region = visit.newest_region
    prepared = views.margin_cache.get(region) if region is not None else None
    return [store.summary_body(row, region.id if region else None, prepared) for row in visit.recordings]


def age_at(subject: Subject, day: date) -> int | None:
    """Whole years on that day from the date of birth, else the age entered."""
    born = subject.date_of_birth
    if born is None:
        return subject.age_years
    return day.year - born.year - ((day.month, day.day) < (born.month, born.day))
