"""Controllers, below the trial runner: the learned one (policy and MCN), the classical LQR and the
baseline, loaded by name or path. Training (engine.learn) builds them; trials and regions run them."""
