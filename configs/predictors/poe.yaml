# The learned product of experts (predictors/poe.py, predictors/experts.py, predictors/kde.py).
neighbours: 48          # training points each kernel-density query sums over (cKDTree nearest, bounded cost)
patches: 12             # environment-contact patches per object (farthest-point selection on its surface)
patch_seed: 7           # fixed, so an object's patches are the same in training and prediction
contact_distance: 0.006 # m: patches at most this high above the table are environment contacts (eq. 10)
fit_samples: 600        # leave-one-out bandwidth fit on this many random samples per expert
max_samples: 60000      # at most this many training samples kept per expert
sigma_p_min: 5.0e-4     # m: smallest position bandwidth; with ang_max the finest kernel the authors used
                        # (the authors' code: 0.0005 m, 2000; docs/poe.md). Simulated pushes are deterministic, so leave-one-out
                        # alone would shrink the kernels to the data's resolution and the rollout, which
                        # leaves the training states, would find no support.
ang_max: 2000           # largest quaternion concentration (angle sigma about 2/sqrt(ang) = 0.045 rad)
temperature: 1.0        # eq. 20: the Boltzmann expert's log density is -E / (kT * temperature). 0.2 (weight of
                        # physics 1 / (kT * temperature) = 500) let the Boltzmann factor drown the experts once the
                        # product's search found the physics minimum (physics_seed): on 4 dev trials (seed 600, 40
                        # training trials) E_av 0.211 at 0.2, 0.176 at 1, 0.239 at 5, 0.336 at 25, physics 0.212
                        # (docs/poe.md, "Diagnosis")
n_particles: 128        # particles of the Boltzmann expert inside the product
population: 24          # differential evolution per step
generations: 25
F: 0.6
CR: 0.9
tol: 0.01               # stop when the best has gained less than this (nats) ...
patience: 4             # ... over this many generations
translation_window: 0.004  # m: search +- this plus twice the finger's step about the previous motion
rotation_window: 0.06      # rad
seeds: 8                # the first expert's heaviest neighbours' motions join the first population
h_min: 0.02             # smallest conditioning width, in units of a dimension's spread
environment_weight: 0.1 # exponent of each environment-contact factor in the product (1: the plain product of
                        # eq. 11 / 20; 0: left out). Chosen on a validation set of 120 real box trials (seed 5,
                        # not an experiment's set), E_av on 10 held-out trials, 100 training trials:
                        #   weight 1:   learned-only 1.02, with physics 0.41
                        #   weight 0.1: learned-only 0.59, with physics 0.23
                        #   weight 0:   learned-only 0.51, with physics 0.27  (see docs/poe.md)
# Switches added with the one-step diagnosis (bench/experts.py, docs/poe.md "Diagnosis"); each is off, or at its
# old value, by default until the ablation there says otherwise.
previous_motion: false  # condition every expert on the object's previous motion in its frame (eq. 1, T^{B_t-1,B_t})
residual: false         # kernels on the motion relative to the previous one (a change of variables, same density)
per_dimension_bandwidths: false  # a conditioning kernel width per dimension (else one per group: a position...)
local_lever: false      # the local contact expert also sees the centre of mass in its contact frame B^l
physics_finger_margin: 0.003  # m: the Boltzmann expert's finger inflation inside the product (physics.yaml: 0.003)
physics_seed: true      # the Boltzmann expert's own minimum (its deterministic solver) seeds each step's DE: the DE
                        # alone lost it (dev, 40 training trials, temperature 0.2: E_av 0.365 unseeded, 0.211 seeded)
finger_friction: true   # the Boltzmann factor counts friction with the finger as physics alone does (0.211 -> 0.210)
experts: [global, local, environment]  # the learned experts that enter the product (with physics: no global)
gap_fill: steady        # a trial whose object.txt holds some steps only (pushtrack import zhou: the first and the
                        # last) trains with the steady motion between them from the finger's first touch
                        # (predictors/poe/gaps.py; docs/poe.md "Learning from the first and last poses"); refuse: an error
