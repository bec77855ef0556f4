"""Perturbation protocols: how a trial starts and what perturbs it, named and shared by regions, evaluations
and the command line (`balance protocol`: engine.commands.protocol).

- `paper`: initial activations equal the first excitations (the paper's anticipation), random ankle states;
  the default, unchanged (BatchedBalanceEnv.reset with no initial activation).
- `unexpected`: the muscles start at the activation of quiet stance (engine.sim.muscle_state).
- `release`: a lean held by a tether at the pelvis, let go without warning (engine.protocols.release).
- `platform`: the support translates, from quiet stance (engine.protocols.platform).
"""

PROTOCOLS = ("paper", "unexpected", "release", "platform")
