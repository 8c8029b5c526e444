# pushtrack experiment fig9 / transfer (pushtrack/experiments/fig9.py). Command-line options override these.
objects: [box, cylinder, polyflap, tallbox]  # fig9: one run of K-fold cross-validation per object (all four: about 4x the box's time)
trials: 40                # real-world trials per object (and as many virtual-world ones, same push plans)
folds: 10                 # section IV-B: 10-fold cross-validation
seed: 0                   # folds, bandwidth fits, differential evolution
record_seed: 9000         # push plans of the recorded trials (object i uses record_seed + 100 i)
physics_particles: 128    # the "physics" configuration's particles (the product uses poe.n_particles)
poe: {}                   # overrides of configs/predictors/poe.yaml
transfer_train: [box, cylinder]
transfer_test: [polyflap, tallbox]
transfer_train_trials: 30 # real trials per training object
transfer_test_trials: 15  # real trials per test object
scene: null               # a scene YAML for the recorded trials (relative to the working directory); null: configs/scene.yaml
physics_config: null      # a physics YAML (a pushtrack fit file or one's own) for physics, +physics and the fits'
                          # start (relative to the working directory; --physics-config); null: configs/predictors/physics.yaml
fit:                      # real+fitted, virtual+fitted: one fit per fold and world (predictors/physics/fit.py);
                          # null leaves them out. Chosen to add about 10 min of CPU to the default run (docs/poe.md)
  trials: 6               # at most this many of the fold's training trials that moved, evenly spaced
  evaluations: 16         # Nelder-Mead evaluations (C_f, C_ff, C_a, centre of mass, support_rim): 8 build the simplex
  samples: 8              # trajectories per trial for kT (0: the base's kT; no fig9 score depends on kT)
  kt_trials: 3            # kT on at most this many of those trials
  kt_passes: 2
