"""Dose-response: region area against strength at matched sampling. Real controller, real trials."""

from pathlib import Path

from engine.analyses.dose_response import DOSE_GROUPS, dose_response, group_profile, write_dose_response
from engine.pages.document import PLOTLY_ASSET
from engine.pages.dose_response import dose_response_figure
from engine.pages.draw import draw_page

SHIPPED = str(Path(__file__).parents[1] / "trained" / "method1")


def test_group_profile_weakens_only_the_group_on_both_sides():
    strength = group_profile(("soleus", "gastroc"), 0.4).strength_vector()
    assert strength[[6, 7, 15, 16]].tolist() == [0.4] * 4  # gastroc and soleus, right then left
    assert sorted(set(strength.tolist())) == [0.4, 1.0]
    assert (
        group_profile(
            ("hamstrings", "glut_max", "iliopsoas", "rect_fem", "vasti", "bifemsh", "gastroc", "soleus", "tib_ant"), 0.7
        ).strength
        == 0.7
    )


def test_weakness_shrinks_the_region_at_matched_sampling(tmp_path):
    groups = {g: DOSE_GROUPS[g] for g in ("all muscles", "dorsiflexors")}
    result = dose_response(SHIPPED, trials=30, seed=0, workers=1, strengths=(1.0, 0.4), groups=groups)
    assert set(result["curves"]) == set(groups)
    for rows in result["curves"].values():
        assert [r["strength"] for r in rows] == [1.0, 0.4]
        assert rows[0]["br_area_share"] == 1.0 and rows[0]["profile_adaptation"] == "trained on this profile"
        assert rows[1]["profile_adaptation"] == "not adapted"
    weak = result["curves"]["all muscles"][1]
    assert weak["br_area_share"] < 0.9 and weak["success_rate"] < result["curves"]["all muscles"][0]["success_rate"]
    assert result["shrink_onset"]["all muscles"]["strength_below_95pct_area"] == 0.4
    assert len(dose_response_figure(result).data) == 2
    page = draw_page(write_dose_response(tmp_path, result), PLOTLY_ASSET)
    assert "Pai and Patton" in page and '<script src="https://cdn' not in page
