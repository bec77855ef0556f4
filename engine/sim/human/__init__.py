"""The human model: the paper model's body scaled to a subject and its strength calibrated to dynamometry norms.

The paper model (engine.model, engine.sim with no body) stays exactly as it is; nothing here changes it.
- body: a subject's height, mass and sex (Body), and the paper model's own (PAPER_BODY);
- scaling: the MuJoCo model and the muscles scaled to a Body, a single model or one copy of a world in place;
- norms: young-adult isometric joint torques by sex and body size, each with its posture and source;
- strength: the model's maximum isometric torque of each joint action, from its own muscles and moment arms;
- calibration: per-muscle strength scales that put the model's torques on the norms (the human reference);
- measured: a profile's strength as measured torque or as a fraction of the norm, turned into muscle scales
  (`balance model strength`: engine.commands.strength).
"""
