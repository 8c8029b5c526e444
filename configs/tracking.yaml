# The particle filter's motion model (tracker/motion.py PhysicsMotion, built by tracker/tracking.py
# motion_model). Every value was set on development trials only: seeds 100 and 101, and 102 and 103 for the
# cylinder (docs/track.md); never on the seed-200 check sets.
#
# Per step: one differential evolution for the weighted mean particle's most likely motion q*, then
# `candidates` motions per particle drawn around q* (and, with own_motion_fraction > 0, around the particle's
# own last motion), scored by the Boltzmann density, one kept by importance resampling.
expert_points: 128          # the expert's object points (open-loop prediction uses 256)
de_population: 16           # the per-step search, warm-started from the last motion
de_generations: 10
candidates: 6
sigma_horizontal: 0.0015    # m per step, each horizontal axis: the proposal's spread about q*
sigma_vertical: 0.0005      # m per step: the silhouette barely sees height (IoU changes by 0.002 per 3 mm), so
                            # a wide vertical proposal let the table's floor reflect the particles into a 3 mm
                            # float (seed-100 box tracks 2.9 mm high on average at 1.5 mm; 1.4 mm at 0.5 mm)
sigma_rotation: 0.015       # rad per step, about the vertical
sigma_tilt: 0.015           # rad per step, about each horizontal axis (0.005 made seed-102/103 cylinders worse)
own_motion_fraction: 0.0    # share of candidates around each particle's own last motion instead of q*: with
                            # 0.5 the spin of a cylinder (invisible) became a random walk of the spin rate
condition_spin: true        # after each step, a symmetric object's spin (invisible) becomes the expert's most
                            # likely spin given the estimated translation and tilt (tracker/symmetry.py)
spin_model: simulated       # while it stands on an end and the finger touches it: for an object in centres_of_mass,
                            # one step simulated in spin_world from the estimate (tracker/simulated_spin.py); else
                            # ("quasi_static" always) the spin for which the table's friction has no moment about
                            # the finger (tracker/quasi_static.py); otherwise, and with "energy" always, the
                            # Boltzmann expert's most likely spin (for a tipping step quasi_static and simulated
                            # search it about the step without twist). With a simulator the filter also retries a badly
                            # explained frame around the simulated step first (tracker/filter.py, docs/track.md)
spin_limits: cone           # quasi_static, standing: the finger's friction cone picks rolling or the zero-moment
                            # spin; "mean" takes their mean. On ground truth (bench/spin_models.py, seeds 102/103)
                            # the mean is closer (0.20 against 0.25 rad of summed spin per trial), but tracking
                            # did not follow: seeds 102+103, filter seeds 0 / 1, mean E_t 4.88 / 5.14 mm and 36 / 35
                            # of 40 never lost, against 4.78 / 5.15 mm and 37 / 37 with the cone
finger_mu: 0.25             # the finger's friction coefficient for quasi_static: the object rolls on the finger when
                            # the push force fits this cone. A guess, as configs/predictors/physics.yaml's C_ff/C_f;
                            # on ground truth (bench/spin_models.py --finger-mu, seeds 102/103) 0.2 / 0.25 / 0.4 leave
                            # the summed spin 0.22 / 0.23 / 0.25 rad off per trial on average
spin_world: virtual         # the mis-tuned simulator (configs/worlds/virtual.yaml), with the centres of mass below
centres_of_mass:            # metres from the geometric centre, object frame; calibrated from tracks, never from truth
  cylinder: [0.0007, -0.0049, 0.0]  # python bench/com_fit.py dev3_cylinder dev4_cylinder: the shipped tracker's tracks
                            # (video only) of 40 development pushes (seeds 102, 103), each tilted step simulated with
                            # 116 candidates; the quadratic fit's minimum across the axis, (0.66, -4.91) mm. Along the
                            # axis the fit is flat and lands outside its grid (20 mm), so it is left at the centre.
                            # Rerun with the final tracker's tracks: (0.67, -3.23) mm; kept as is (docs/track.md)
physics:                    # replaces these keys of configs/predictors/physics.yaml for the filter's expert
  C_f: 4.4                  # table friction (physics.yaml: 4.0, mu 0.41): at 4.4 (mu 0.45) the expert tilts an upright
                            # cylinder rather than slide it from a push ~78 mm high instead of ~86 mm. Seeds 102 / 103,
                            # final tracker: 4.0 -> 4.48 / 5.55 mm, 19 / 17 of 20 never lost; 4.4 -> 4.57 / 5.19 mm,
                            # 20 / 18 (4.8, with the spin model alone: 15 of 20 on seed 103, against 16 at 4.4)
  finger_model: surface     # contact on the surface, not on 128 particles: spinning a cylinder moves no surface
  C_ff: 2.0                 # friction with the finger, set on seed-100 cylinder spins (see docs/track.md)
  finger_contact: 0.005     # m: tracked poses are off by 1-3 mm, so the contact must not hinge on 2 mm
  de:
    rotation_window: 0.15   # rad about the last motion (prediction: 0.06): a toppling cylinder falls 10-25 deg
                            # per frame; seed-102 trial 2 was lost (E_t 40 mm) at 0.06, kept (20 mm) at 0.15
    polish: 1               # coordinate line searches after the DE: the spin is a flat direction of E
