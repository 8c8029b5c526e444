# Constants of the minimum-energy (Boltzmann) expert, eq. 13-19 (predictors/physics.py).
#
# Units and normalisation (the paper's own footnote: "work functions ... do not even preserve physical
# units"). Each term is normalised as the authors' early code did ("averaged over the points it counts"),
# except penetration, which is a constraint and must not get weaker as N grows:
#   E_a = C_a * | mean_i (q v_i - 2 v_i + v_i,prev) |         metres          (eq. 14, sum / N)
#   E_g = -C_g * mean_i G . (q v_i - v_i),  |G| = gravity     m^2/s^2         (eq. 15, sum / N)
#   E_f = C_f * mean_{i in V_f} |q v_i - v_i|_tangential       metres          (eq. 16, sum / |V_f|)
#   E_r = C_r * sum_{i in V_r} d_i                             metres          (eq. 17, plain sum)
# With G in m/s^2 and C_g = 1, E_g is the potential energy per kg; C_f = mu * gravity then makes E_f the
# Coulomb work per kg of sliding on the table with friction coefficient mu.  How each value was set is in
# docs/physics.md ("How the constants were set").
n_particles: 256
surface_fraction: 0.5    # this share of the particles lies on the mesh surface, the rest inside it
gravity: 9.81            # |G|, m/s^2, pointing down (-z in the world)
C_a: 1.0                 # the authors' early code's "momentum" constant 1 (docs/physics.md)
C_g: 1.0                 # G already carries |g|: the potential energy per kg
C_f: 4.0                 # = mu * gravity with a guessed table friction mu ~ 0.4 (the real mu is unknown to us)
C_r: 1000.0              # the authors' early code's penetration constant 1000 (docs/physics.md)
kT: 0.01                 # Boltzmann temperature k*T (eq. 18): set so that --samples spread about as far as physics errs on seed-7 trials
finger_margin: 0.003     # m: the finger is inflated by this (particles are a sample, the surface lies beyond them)
ground_contact: 0.002    # m: particles this close to the table count as in contact (V_f)
ground_margin: 0.0       # m: particles below z = ground_margin penetrate the table
friction_tangential: true  # eq. 16 on the displacement's horizontal part (Coulomb: no friction lifting off)
friction_norm: 1.0       # eq. 16's mean over V_f as a power mean (mean |slide|^p)^(1/p), p in [1, 4]: 1 sums Coulomb's
                         # law over the support; 2 gives a planar turn the quadratic limit surface's friction (docs/physics.md)
C_ff: 1.0                # friction with the finger (section III-A's "two objects in contact"): ~ mu_finger * C_f
finger_contact: 0.002    # m: particles this close to the (inflated) finger slide against it
finger_model: particles  # E_r and friction with the finger over the particles (eq. 17); "surface": one contact
                         # measured on a dense surface sample (predictors/finger_contact.py; the tracker's choice)
com_offset: null         # the centre of mass, m from the mesh's volume centroid (object frame): eq. 15 at it, and the
                         # table's support pressure centred under it; null: the particles' centroid, uniform support
support_rim: 0.0         # the support pressure's radial slope in [-8, 8]: > 0 towards the rim, < 0 the centre
                         # (predictors/physics/energy.py support_weights; pushtrack fit fits both, docs/physics.md)
acceleration: rms        # eq. 14 per particle, sqrt(mean |a_i|^2), so spin changes cost too; "sum": the paper's |sum a_i|
particle_placement: even # deterministic (predictors/physics/particles.py): Lloyd-relaxed Halton points inside, farthest-
                         # point sampling on the surface; "random": uniform draws from the run's generator
solver: local            # eq. 12's minimiser: "local", deterministic (predictors/physics/solver.py); "de", the paper's
                         # differential evolution below (random: the most likely trajectory then depends on --seed)
local:                   # damped Newton from zero motion, the previous motion and the finger's step, on the energy
  smoothing_start: 0.001   # smoothed by a width (m) shrinking geometrically from this
  smoothing_end: 1.0e-8    # to this (the exact energy is then within ~1e-7 of the smoothed one)
  smoothing_stages: 6
  iterations: 20           # Newton steps per stage at most
  tie: 1.0e-8              # energies closer than this keep the earlier candidate (zero motion, then the previous motion)
de:                      # differential evolution (eq. 12), our own vectorised current-to-best/1/bin
  population: 24
  generations: 20
  F: 0.6
  CR: 0.9
  tol: 1.0e-7            # stop when the population's energy spread falls below this
  translation_window: 0.004   # m: search +- this (plus twice the finger's step) about the previous motion
  rotation_window: 0.06       # rad: search +- this about the previous motion
  polish: 0                   # rounds of coordinate line searches from the best (scipy's DE polishes too; 0: none)
sampling:                # --samples K: importance resampling of motions around the minimum at each step
  proposals: 48
  translation_sigma: 0.0015   # m
  rotation_sigma: 0.02        # rad
