# The tracker's settings (pushtrack track, pushtrack bootstrap; read by tracker/settings.py). Each comment
# says what a value means and how to set it. How the shipped values were chosen, with the measurements, is
# in docs/track.md ("How the settings were chosen"). Set them on development pushes of your own, never on
# the pushes that score the tracker. An object's own measured properties (the cylinder's centre of mass)
# are not here but in its configs/objects/NAME.yaml, under calibration:.

filter:                       # the particle filter (tracker/filter.py)
  resample_fraction: 0.5      # resample when the effective sample size falls below this share of the
                              # particles: higher resamples more often (less degeneracy, less diversity)
  retry_iou_drop: 0.04        # IoU: when the best particle explains a frame this much worse than the recent
                              # frames' median best, the step is proposed again, wider. Lower retries more often,
                              # each retry costs another proposal; set it from the IoU drop of the frames where
                              # your tracks lose the object (a fall, a fast turn)
  retry_fit: iou              # what "explains worse" compares: iou, the best particle's silhouette IoU;
                              # iou_and_shading, that plus the shading term over the sharpness (a fall along the
                              # line of sight keeps the IoU and breaks the shading); or log_likelihood, its whole
                              # log-likelihood over the sharpness, which the crease term moves too (it can rise
                              # while the silhouette falls apart: a fall's hidden creases)
  retry_window: 10            # informative frames in that median
  retry_spreads: [3.0, 9.0]   # the retries' widening of the proposal and of the q* search box, tried in turn;
                              # the largest should cover the fastest motion to follow in one frame ([] and
                              # retry_simulated: false never retry)
  retry_simulated: true       # retry first around one simulated step (simulation: below), for any object tracked
                              # with its arm's joints
  retry_while_falling: false  # try every retry, whatever the fit, while the object tips or falls (the simulated
                              # branch's test): the motion model lags a fall, which speeds up from frame to frame

observation:                  # segmentation and the silhouette likelihood (tracker/observation/)
  sharpness: 40.0             # log-likelihood per unit of IoU between a particle's silhouette and the frame's
                              # (pushtrack track --sharpness overrides it): higher trusts the image more and
                              # collapses the particles faster
  erosions: 1                 # 1-pixel erosions of each rendered silhouette, to match a segmentation that loses
                              # the object's blended border pixels; set it so the true pose's IoU is best
                              # unmoved (0: the plain fill)
  max_chroma_distance: 0.18   # a pixel is the object's when its chromaticity (r, g, b)/(r + g + b) lies within
                              # this of the object's colour: raise it for a noisier camera, lower it when the
                              # background has a similar hue
  min_saturation: 40          # HSV saturation floor (0-255): drops the grey table
  min_value: 25               # HSV value floor (0-255): drops the dark arm and black frames
  min_neighbours: 3           # a pixel is kept when this many of the 3 x 3 around it (itself included) pass:
                              # drops isolated specks of compression noise
  min_pixels: 12              # fewer object pixels make a frame no information (hidden, out of view, black)
  occluder_dilation: 2        # pixels by which the drawn arm and finger grow before their pixels become unknown:
                              # about the arm model's and the calibration's error in pixels

creases:                      # the internal-edge term of the likelihood (tracker/observation/creases.py)
  weight: 4.0                 # nats per pixel of the visible creases' mean distance to the frame's edges; 0 leaves
                              # the term out. It matters where the silhouette is ambiguous (a cylinder tilting
                              # along the line of sight); too high follows background edges
  min_angle_deg: 30.0         # degrees: edges whose two faces meet at a smaller angle are not creases (keep a
                              # cylinder's rims, drop its side facets)
  spacing: 0.002              # metres between samples along a crease: about a pixel at the working distance
  canny_low: 20               # Canny's hysteresis thresholds on the grey frame (8-bit gradient): low enough to
  canny_high: 50              # find the rim between two lit faces, high enough to miss compression noise
  cap: 4.0                    # pixels: distances are truncated here, so an edge the detector misses costs no more
  prior_samples: 4.0          # samples at cap/2 added to every pose's mean, so hiding every crease is neither
                              # rewarded nor punished

shading:                      # the shading term of the likelihood (tracker/observation/shading.py): under distant light
                              # a uniformly coloured plane is lit evenly, so the frame's brightness over each of a
                              # pose's visible planes should barely vary; it tells a box that fell along the line of
                              # sight, whose silhouette hardly changes, from one still standing
  weight: 0.0                 # nats per grey level of the mean deviation from each plane's mean brightness; 0 (the
                              # shipped value) leaves the term out. Tried at 0.3 and 0.6 with retry_fit:
                              # iou_and_shading and relocation.fall_steps: 3: no more tallboxes kept (docs/track.md)
  cap: 30.0                   # grey levels: deviations are truncated here (a shadow, a highlight, a stray pixel)
  prior_samples: 4.0          # samples at cap/2 added to every pose's mean, so hiding every face is neither rewarded
                              # nor punished
  spacing: 0.004              # metres between the surface samples: about a pixel or two at the working distance

motion:                       # the physics motion model (tracker/motion.py PhysicsMotion). Per step: one
                              # differential evolution for the weighted mean particle's most likely motion q*,
                              # then `candidates` motions per particle drawn around q*, scored by the Boltzmann
                              # density (eq. 18), one kept by importance resampling
  expert_points: 128          # the expert's object points: more is steadier and slower (prediction uses 256)
  de_population: 16           # the per-step search, warm-started from the last motion: raise both if q* is
  de_generations: 10          # noisy from step to step
  candidates: 6               # candidate motions per particle and step
  sigma_horizontal: 0.0015    # m per step, each horizontal axis: the proposal's spread about q*; about the
                              # expert's error per step
  sigma_vertical: 0.0005      # m per step: keep it below what the camera resolves in height, or the table's
                              # floor pushes the particles up
  sigma_rotation: 0.015       # rad per step, about the vertical
  sigma_tilt: 0.015           # rad per step, about each horizontal axis
  own_motion_fraction: 0.0    # share of the candidates drawn around each particle's own last motion instead
                              # of q*; keep 0 for an object whose spin no silhouette shows (the spin rate
                              # becomes a random walk)

constant_velocity:            # the baseline random walk, --motion cv (tracker/motion.py ConstantVelocityMotion)
  sigma_translation: 0.002    # m per step, per axis: about the largest change of velocity in one step
  sigma_rotation: 0.02        # rad per step, per axis

simulation:                   # one step of the push simulated from the estimate (tracker/simulation.py, sim/step.py),
                              # for any object tracked with its arm's joints: the inertia of a fall, and the finger
                              # holding a leaning object, which the quasi-static expert lacks
  world: virtual              # the world profile simulated in (configs/worlds/, a name or a path): your best
                              # guess of the scene's friction and masses; an object's calibrated centre of mass
                              # (configs/objects/NAME.yaml) replaces the profile's
  tipping_tilt_deg: 3.0       # degrees: while the estimate, or the pose the expert's most likely motion gives it,
                              # lies this far off every face of the object's convex hull (tipping over an edge,
                              # falling), part of the particles are proposed around the simulated step. Above a
                              # still estimate's tilt noise; a polygonal cylinder on its side reads up to half its
                              # facets' angle
  share: 0.5                  # the share of the particles proposed around the simulated step then, the rest
                              # around the expert's most likely motion (0: only the retry simulates)
  speed_spread: 1.0           # each of those particles' simulated motion is scaled by 1 + speed_spread u, u uniform
                              # in [0, 1]: a fall speeds up from frame to frame, and a step simulated from a track
                              # that trails it is too slow. Development tallboxes (seeds 500 / 501), never lost:
                              # 0: 29 of 40, 1: 32, 2: 32 (docs/track.md); 0 proposes the simulated step as it is

tipping:                      # the onset of a fall: a push either slides an object standing on a face or tips it
                              # over the support edge it points at (tracker/tipping.py), and which depends on the
                              # hidden centre of mass; the expert's energy hardly tells the two apart there
  share: 0.25                 # the share of the particles proposed around the expert's most likely tip about that
                              # edge, while the push could tip it (0: never)
  slack: 0.35                 # the tip is proposed while mu h > (1 - slack) b: mu the expert's table friction
                              # (physics: C_f / gravity), h the push's height, b the lever of the mesh's centroid
                              # about the edge. Set it from how far the centre of mass may lie off the centroid
                              # (an offset e makes it about e / b) and how well C_f is known
  support_band: 0.002         # m: hull vertices this close to the lowest one are the face it stands on
  max_angle: 0.1              # rad: the largest tip per step searched (a push of a few mm at the object's top)
  angles: 20                  # grid points of that search (one energy call)

relocation:                   # the filter's last retry of a badly explained frame: a search of the frame itself
                              # (tracker/relocation.py) over poses resting on the table near the best particle,
                              # by the likelihood alone, for when every prediction from the estimate is wrong with
                              # it (a box toppled too early, a fall trailed by frames)
  share: 0.5                  # the share of the particles proposed around the pose found (0: never search); the
                              # rest keep the motion model's proposal, so a wrong find cannot take the whole set
  samples: 200                # poses per iteration, each iteration one likelihood call: the search costs about
  iterations: 3               # samples x iterations / particles frames' worth of rendering
  elite: 0.1                  # the share of an iteration's best poses that the next one is drawn around
  sigma_tilt: 0.35            # rad: the first iteration's spread of the tip about each horizontal axis (about the
                              # lowest point, so a tip turns about an edge); cover the tilt one fall can gain on a
                              # track in the frames before the retry catches it
  sigma_yaw: 0.15             # rad, about the vertical
  sigma_shift: 0.01           # m, horizontally after the tip
  fall_steps: 0               # the search starts from the best of the start and of falls onto each face of the
                              # object's convex hull (turned about its lowest point), each at 1/fall_steps, 2/...,
                              # 1 of the way: where a fall that the track trailed is, or ends (0, shipped: the start
                              # only; docs/track.md, "The shading term and the falls tried first")
  fall_max_angle_deg: 120.0   # degrees: faces farther than this turn from facing down are not fallen onto in one go
  fall_reach: 0.04            # m: each fall is also tried shifted on a 5 x 5 grid up to this far horizontally (a fall
                              # the track trailed ends away from the track): about the object's half length
  fall_yaw_deg: 20.0          # degrees: and turned about the vertical by 5 yaws up to this (a fall seldom keeps its
                              # heading); the falls tried cost about (faces x fall_steps x 125) / particles frames

spin:                         # a rotationally symmetric object's spin about its axis, which no silhouette shows
                              # (tracker/spin/); an object without a symmetry axis uses none of this
  condition: true             # after each step, give the spin its most likely value given the estimated
                              # translation and tilt (false: the spin the proposal happened to draw)
  model: simulated            # how, while the object stands on an end and the finger touches it:
                              # quasi_static: the spin for which the table's friction has no moment about the
                              #   finger, or rolling on the finger when its friction cone allows (tracker/spin/
                              #   quasi_static.py); lying on its side, rolling on the table; otherwise energy's;
                              # energy: always the Boltzmann expert's most likely spin (tracker/spin/symmetry.py);
                              # simulated: quasi_static, but standing in contact one step simulated
                              #   (tracker/spin/simulated.py, in simulation.world), for an object whose
                              #   configs/objects/NAME.yaml has a calibration: (its centre of mass), tracked with
                              #   its arm's joints. Other objects get quasi_static
  limits: cone                # quasi_static, standing: "cone" lets the finger's friction cone pick rolling on the
                              # finger or the zero-moment spin; "mean" takes their mean
  finger_mu: 0.25             # the finger's friction coefficient for "cone" (the object rolls on the finger when
                              # the push force fits this cone): the finger's material on the object's, as
                              # configs/predictors/physics.yaml's C_ff / C_f
  standing_tilt_deg: 5.0      # degrees: an axis this close to the vertical stands, this close to the horizontal
                              # lies; between, the object is tipping. About a still estimate's wobble
  lying_exit_deg: 15.0        # degrees: once lying, the object lies until its axis rises this far above the
                              # horizontal (above a rolling estimate's wobble)
  search_window: 0.06         # rad: energy searches the spin within this of the step's own
  search_points: 25           # points per grid of that search (a coarse grid, then a fine one around its best)
  symmetry_points: 4000       # the symmetry test: random points turned about each principal axis by 37, 71 and
  symmetry_tolerance: 0.03    # 113 deg; an axis counts when at most this share of the inside points change side.
                              # Between a polygonal cylinder's share and a square prism's (docs/track.md)
  outline_points: 72          # points along each end's support outline (quasi_static's pressure)
  outline_band: 0.001         # m: vertices this close to an end belong to its outline
  moment_reach: 0.3           # rad per step: the zero-moment spin is searched within this of the step's spin;
                              # above the fastest spin of one step
  moment_grid: 1201           # grid points of that search (refined linearly between two)

physics:                      # replaces these keys of configs/predictors/physics.yaml for the filter's expert
  solver: de                  # the per-step search: differential evolution (the deterministic solver needs
                              # finger_model: particles)
  C_f: 4.4                    # table friction, mu times gravity: it sets the push height above which an upright
                              # object tilts rather than slides; set it from pushes of your table that topple
  finger_model: surface       # the finger's contact on the object's surface, not over the expert's particles:
                              # turning a symmetric object then moves no contact
  C_ff: 2.0                   # friction with the finger, about mu_finger times C_f
  finger_contact: 0.005       # m: within this of the surface the finger's friction counts; above the tracked
                              # poses' error
  de:
    rotation_window: 0.15     # rad about the last motion (prediction: 0.06): the fastest turn to follow in one
                              # frame, a toppling object's fall
    polish: 1                 # coordinate line searches after the DE: the spin is a flat direction of the energy
