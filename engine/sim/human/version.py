"""The human model's version: a result computed on one version is compared only with results of the same.

A norm table (engine.norms) records the version its virtual subjects ran on, and a region its own
(engine.sim.config.model_record); the service reads a region against a table of the same version only.
Versions, newest last:
1. 2026-12-24: the body scaled to a subject, strength calibrated at each norm's peak angle.
2. 2026-12-24: the triceps surae's rigid tendons at their loaded length (engine.sim.human.calibration), which
   puts the plantarflexion torque at standing angles on the norms' torque-angle curve (it was 1.6 times it).
"""

HUMAN_MODEL_VERSION = 2
"""The current version; results that record none were computed on version 1."""
